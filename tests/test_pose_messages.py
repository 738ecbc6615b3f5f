"""Pose/push message conversions and the [start, end] in `base` contract."""

import numpy as np
import pytest
from geometry_msgs.msg import Pose, PoseArray
from std_msgs.msg import Header

from ocmpc_core.pose_messages import (
    PushMessageError,
    msg_to_poses,
    poses_to_msg,
    push_from_msg,
    push_to_msg,
)


def test_poses_round_trip():
    xyz = np.array([[0.6, 0.1, 0.02], [0.7, -0.1, 0.02]])
    yaw = np.array([0.3, -2.0])
    xyz2, yaw2 = msg_to_poses(poses_to_msg(xyz, yaw, Header(frame_id="base")))
    np.testing.assert_allclose(xyz2, xyz)
    np.testing.assert_allclose(yaw2, yaw)


def test_push_round_trip_and_contract():
    msg = push_to_msg(np.array([0.6, 0.0]), np.array([0.64, 0.01]), 0.0, Header(frame_id="base"))
    start, end = push_from_msg(msg)
    assert start.tolist() == [0.6, 0.0] and end.tolist() == [0.64, 0.01]
    msg.header.frame_id = "camera_color_optical_frame"
    with pytest.raises(PushMessageError, match="frame 'camera_color_optical_frame'"):
        push_from_msg(msg)
    with pytest.raises(PushMessageError, match="exactly 2 poses"):
        push_from_msg(PoseArray(header=Header(frame_id="base"), poses=[Pose()] * 3))
