"""geometry_msgs conversions for the graph's two pose contracts: object poses and pushes.

Object poses: PoseArray in `base`, index = object id, position = centre (metres), orientation =
yaw about z. A push: PoseArray [start, end] in `base`, positions at table height. Message types
only; no rclpy, so these are unit-testable.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion

from .camera_model import CameraModel, pose_matrix


class PushMessageError(ValueError):
    """A push message that does not follow the [start, end] in `base` contract."""


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def quaternion_yaw(q: Quaternion) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


def poses_to_msg(xyz: np.ndarray, yaw: np.ndarray | None, header) -> PoseArray:
    """(N, 3) centres (and N yaws, default 0) -> PoseArray with the given header."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    yaws = np.zeros(len(xyz)) if yaw is None else np.asarray(yaw, dtype=np.float64).reshape(-1)
    msg = PoseArray(header=header)
    msg.poses = [
        Pose(position=Point(x=float(x), y=float(y), z=float(z)), orientation=yaw_quaternion(a))
        for (x, y, z), a in zip(xyz, yaws)
    ]
    return msg


def msg_to_poses(msg: PoseArray) -> tuple[np.ndarray, np.ndarray]:
    """PoseArray -> ((N, 3) centres, (N,) yaws)."""
    xyz = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses]).reshape(-1, 3)
    return xyz, np.array([quaternion_yaw(p.orientation) for p in msg.poses])


def push_to_msg(start_xy: np.ndarray, end_xy: np.ndarray, table_z: float, header) -> PoseArray:
    xyz = np.array([[*np.asarray(start_xy)[:2], table_z], [*np.asarray(end_xy)[:2], table_z]])
    return poses_to_msg(xyz, None, header)


def push_from_msg(msg: PoseArray, base_frame: str = "base") -> tuple[np.ndarray, np.ndarray]:
    """PoseArray [start, end] -> (start_xy, end_xy); raises PushMessageError on a broken contract.

    An empty frame_id is taken as `base_frame` (many CLI tools leave it blank).
    """
    if msg.header.frame_id not in ("", base_frame):
        raise PushMessageError(
            f"push is in frame '{msg.header.frame_id}', expected '{base_frame}'"
        )
    if len(msg.poses) != 2:
        raise PushMessageError(
            f"push must hold exactly 2 poses [start, end], got {len(msg.poses)}"
        )
    xyz, _ = msg_to_poses(msg)
    return xyz[0, :2], xyz[1, :2]


def camera_from_msgs(info, camera_pose) -> CameraModel:
    """CameraModel from a sensor_msgs/CameraInfo and the optical frame's pose (PoseStamped in
    `base`).
    """
    p = camera_pose.pose
    T = pose_matrix(
        [p.position.x, p.position.y, p.position.z],
        [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
    )
    return CameraModel.from_camera_info(info, T)
