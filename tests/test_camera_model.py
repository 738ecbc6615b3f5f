"""The camera model: projection and back-projection agree, CameraInfo round trips, edge cases."""

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo

from ocmpc_core.camera_model import (
    CameraModel,
    pose_matrix,
    quaternion_from_rotation,
    rotation_from_quaternion,
)


def tilted_camera(width=160, height=120) -> CameraModel:
    """A camera 0.8 m above the table, looking down and tilted 20 deg towards the robot."""
    tilt = np.radians(20)
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    about_x = np.array(
        [[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]]
    )
    T = np.eye(4)
    T[:3, :3] = down @ about_x
    T[:3, 3] = [0.9, 0.05, 0.8]
    return CameraModel.from_vertical_fov(width, height, 50.0, T)


def test_quaternion_round_trip():
    rng = np.random.default_rng(1)
    for q in rng.normal(size=(20, 4)):
        q /= np.linalg.norm(q)
        q2 = quaternion_from_rotation(rotation_from_quaternion(q))
        assert min(np.abs(q - q2).max(), np.abs(q + q2).max()) < 1e-9


def test_project_and_back_project_with_depth():
    cam = tilted_camera()
    rng = np.random.default_rng(2)
    pts = np.column_stack(
        [rng.uniform(0.5, 0.9, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.05, 0.1, 50)]
    )
    uv = cam.project(pts)
    depth = (pts @ cam.T_camera_base[:3, :3].T + cam.T_camera_base[:3, 3])[:, 2]
    np.testing.assert_allclose(cam.pixel_depth_to_base(uv, depth), pts, atol=1e-9)


def test_pixel_to_plane_meets_the_plane_and_reprojects():
    cam = tilted_camera()
    px = np.array([[0, 0], [159, 119], [80.5, 33.25]])
    pts = cam.pixel_to_plane(px, plane_z=-0.03)
    np.testing.assert_allclose(pts[:, 2], -0.03)
    np.testing.assert_allclose(cam.project(pts), px, atol=1e-9)


def test_invalid_inputs_give_nan_not_bogus_points():
    cam = tilted_camera()
    out = cam.pixel_depth_to_base([[10, 10], [20, 20], [30, 30]], [np.nan, 0.0, np.inf])
    assert np.isnan(out).all()
    assert np.isnan(cam.project([[0.9, 0.05, 2.0]])).all()  # behind the camera
    assert np.isnan(cam.pixel_to_plane([[80, 60]], plane_z=1.5)).all()  # plane above the camera
    with pytest.raises(ValueError, match="shape"):
        cam.project([1.0, 2.0])


def test_camera_info_round_trip():
    cam = tilted_camera()
    info = CameraInfo(**cam.camera_info_fields())
    again = CameraModel.from_camera_info(info, cam.T_base_camera)
    np.testing.assert_allclose(again.K, cam.K)
    assert (again.width, again.height) == (160, 120)
    with pytest.raises(ValueError, match="not calibrated"):
        CameraModel.from_camera_info(CameraInfo(width=4, height=4), cam.T_base_camera)


def test_resized_keeps_pixel_centres():
    cam = tilted_camera(160, 120)
    big = cam.resized(640, 480)
    p = [[0.7, 0.0, 0.0]]
    np.testing.assert_allclose((cam.project(p) + 0.5) * 4 - 0.5, big.project(p), atol=1e-9)


def test_extrinsics_must_be_a_rotation():
    T = pose_matrix([0, 0, 1], [0, 0, 0, 1])
    T[:3, :3] *= 2
    with pytest.raises(ValueError, match="orthonormal"):
        CameraModel.from_vertical_fov(10, 10, 50, T)
