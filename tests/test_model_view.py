"""The model view: any camera image -> the models' 128 px table view, with an exact camera."""

import numpy as np
import pytest

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.model_view import ModelView, ModelViewError, require_view_camera, to_view
from ocmpc_sim_bridge.camera_presets import PRESETS, cell_config


def test_the_models_own_camera_is_its_view_untouched():
    cam = cell_config("model").camera_model()
    view = ModelView.for_camera(cam)
    assert view.identity and (view.x0, view.y0, view.side) == (0, 0, 128)
    np.testing.assert_allclose(view.view_camera.K, cam.K)
    img = np.random.default_rng(0).integers(0, 255, (128, 128, 3), dtype=np.uint8)
    assert np.array_equal(view.image(img), img)


@pytest.mark.parametrize("preset", ["kinect2_hd", "kinect2_qhd", "kinect2_sd"])
def test_kinect_views_keep_the_geometry_exact(preset):
    cam = cell_config(preset).camera_model()
    view = ModelView.for_camera(cam)
    assert not view.identity and view.side <= min(cam.width, cam.height)
    rng = np.random.default_rng(1)
    points = np.column_stack(
        [rng.uniform(0.43, 0.87, 20), rng.uniform(-0.22, 0.22, 20), rng.uniform(0.0, 0.04, 20)]
    )
    # the view's camera projects exactly where the crop + resize moves the full image's pixels
    np.testing.assert_allclose(
        view.view_camera.project(points), view.to_view_px(cam.project(points)), atol=1e-9
    )
    np.testing.assert_allclose(
        view.to_camera_px(view.to_view_px(cam.project(points))), cam.project(points), atol=1e-9
    )
    # and the whole workspace lies inside the 128 px view
    corners = np.array([[x, y, 0.0] for x in (0.43, 0.87) for y in (-0.22, 0.22)])
    px = view.view_camera.project(corners)
    assert (px > 0).all() and (px < 127).all()


def test_a_rendered_object_lands_where_the_view_camera_says(cell):
    """Real rendering at qhd: the object's mask centroid in the view is at its projected centre."""
    from ocmpc_sim_bridge.push_cell import PushCell

    qhd = PushCell(cell_config("kinect2_qhd"))
    try:
        states = qhd.reset(5, n_objects=2)
        frame = qhd.render(segmentation=True)
        view = ModelView.for_camera(qhd.camera)
        seg = view.depth(frame.segmentation.astype(np.float32))
        for k, s in enumerate(states):
            v, u = np.nonzero(seg == k + 1)
            fv, fu = np.nonzero(frame.segmentation == k + 1)
            full_centroid = view.to_view_px(np.array([[fu.mean(), fv.mean()]]))[0]
            assert np.hypot(u.mean() - full_centroid[0], v.mean() - full_centroid[1]) < 0.3
            top = [*s.xy, qhd.config.table_z + qhd.objects[k].height]
            centre = view.view_camera.project(np.array([top]))[0]
            # the mask also holds the side walls seen in perspective: within 2 px of the centre
            assert np.hypot(u.mean() - centre[0], v.mean() - centre[1]) < 2.0
    finally:
        qhd.close()


def test_images_of_other_sizes_and_bad_rois_are_refused_with_the_reason():
    cam = cell_config("kinect2_qhd").camera_model()
    view = ModelView.for_camera(cam)
    with pytest.raises(ModelViewError, match="colour image is 640x480 but the camera is 960x540"):
        view.image(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ModelViewError, match="another aspect ratio"):
        ModelView.for_image(cam, 640, 480)
    goal_view, img = to_view(cam, np.zeros((1080, 1920, 3), np.uint8))  # same aspect: accepted
    assert (
        img.shape == (128, 128, 3)
        and abs(goal_view.view_camera.K[0, 0] - view.view_camera.K[0, 0]) < 1.0
    )
    with pytest.raises(ModelViewError, match="move the camera up or shrink the ROI"):
        ModelView.for_camera(cam, side_m=1.2)
    with pytest.raises(ModelViewError, match="pass ModelView.for_camera"):
        require_view_camera(cam, 128)


def test_every_preset_has_the_table_square_in_view():
    for name in PRESETS:
        ModelView.for_camera(cell_config(name).camera_model())
    ModelView.for_camera(cell_config("kinect2_qhd", 640, 480).camera_model())
    K = np.array([[200.0, 0, 63.5], [0, 200.0, 63.5], [0, 0, 1]])  # narrow: sees 0.38 m
    with pytest.raises(ModelViewError):
        ModelView.for_camera(
            CameraModel(K, 128, 128, cell_config("model").camera_model().T_base_camera)
        )
