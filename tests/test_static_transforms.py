"""The static TF tree: lookups along chains, across branches, and clear refusals."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from tf2_msgs.msg import TFMessage

from ocmpc_core.camera_model import T_LINK_OPTICAL, pose_matrix
from ocmpc_core.pose_messages import add_tf_message, transform_matrix, transform_stamped
from ocmpc_core.static_transforms import StaticTransforms, TransformLookupError


def _random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return pose_matrix(rng.normal(size=3), q / np.linalg.norm(q))


def test_a_calibration_and_a_driver_frame_join_into_the_camera_pose():
    rng = np.random.default_rng(0)
    T_base_link = _random_pose(rng)
    tree = StaticTransforms()
    tree.set("camera_link", "camera_color_optical_frame", T_LINK_OPTICAL)  # the driver's
    tree.set("base", "camera_link", T_base_link)  # the calibration's, arriving later
    T = tree.lookup("base", "camera_color_optical_frame")
    np.testing.assert_allclose(T, T_base_link @ T_LINK_OPTICAL, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("camera_color_optical_frame", "base"),
                               np.linalg.inv(T), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("base", "base"), np.eye(4), atol=1e-12)


def test_lookups_across_branches_and_a_newer_transform_replaces_the_older():
    rng = np.random.default_rng(1)
    A, B, C = (_random_pose(rng) for _ in range(3))
    tree = StaticTransforms()
    tree.set("base", "table", A)
    tree.set("base", "camera_link", B)
    np.testing.assert_allclose(tree.lookup("table", "camera_link"), np.linalg.inv(A) @ B,
                               atol=1e-12)
    tree.set("base", "camera_link", C)  # a recalibration
    np.testing.assert_allclose(tree.lookup("table", "camera_link"), np.linalg.inv(A) @ C,
                               atol=1e-12)


def test_unknown_and_unconnected_frames_and_loops_are_refused_by_name():
    tree = StaticTransforms()
    with pytest.raises(TransformLookupError, match="'base'.*none yet"):
        tree.lookup("base", "camera_link")
    tree.set("base", "camera_link", np.eye(4))
    with pytest.raises(TransformLookupError, match="'kinect2_rgb_optical_frame'.*known: base, "
                                                   "camera_link"):
        tree.lookup("base", "kinect2_rgb_optical_frame")
    tree.set("world", "table", np.eye(4))
    with pytest.raises(TransformLookupError, match="unconnected trees.*'base' and 'world'"):
        tree.lookup("base", "table")
    tree.set("camera_link", "base", np.eye(4))
    with pytest.raises(TransformLookupError, match="loop"):
        tree.lookup("base", "camera_link")
    with pytest.raises(ValueError, match="both frame names"):
        tree.set("", "camera_link", np.eye(4))


def test_transform_messages_round_trip_and_fill_a_tree():
    rng = np.random.default_rng(2)
    T = _random_pose(rng)
    msg = transform_stamped("base", "camera_link", T, Time(sec=3))
    assert (msg.header.frame_id, msg.child_frame_id, msg.header.stamp.sec) == (
        "base", "camera_link", 3)
    np.testing.assert_allclose(transform_matrix(msg.transform), T, atol=1e-12)
    nameless = transform_stamped("base", "x", T, Time())
    nameless.child_frame_id = ""
    tree = add_tf_message(StaticTransforms(), TFMessage(transforms=[msg, nameless]))
    assert tree.frames() == {"base", "camera_link"}
    np.testing.assert_allclose(tree.lookup("base", "camera_link"), T, atol=1e-12)


def test_the_optical_frame_looks_along_the_links_x_axis():
    """REP 103: optical z (forward) is the body's x, optical x (right) the body's -y."""
    R = T_LINK_OPTICAL[:3, :3]
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(R @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, -1])
    assert np.isclose(np.linalg.det(R), 1.0)
