"""geometry_msgs conversions for the graph's pose contracts: object poses, pushes, transforms.

Object poses: PoseArray in `base`, index = object id, position = centre (metres), orientation =
yaw about z. A push: PoseArray [start, end] in `base`, positions at table height. Frames (the
camera's pose among them) travel as TransformStamped on /tf_static. Message types only; no rclpy,
so these are unit-testable.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseArray,
    Quaternion,
    Transform,
    TransformStamped,
    Vector3,
)

from .camera_model import pose_matrix, quaternion_from_rotation
from .static_transforms import StaticTransforms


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


def transform_matrix(transform: Transform) -> np.ndarray:
    """geometry_msgs/Transform -> 4x4 T_parent_child."""
    t, q = transform.translation, transform.rotation
    return pose_matrix([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])


def transform_stamped(parent: str, child: str, T_parent_child: np.ndarray,
                      stamp) -> TransformStamped:
    """4x4 T_parent_child -> TransformStamped (`child` posed in `parent`), as /tf_static has it."""
    T = np.asarray(T_parent_child, dtype=np.float64).reshape(4, 4)
    q = quaternion_from_rotation(T[:3, :3])
    msg = TransformStamped(child_frame_id=child, transform=Transform(
        translation=Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
        rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))
    msg.header.frame_id, msg.header.stamp = parent, stamp
    return msg


def add_tf_message(tree: StaticTransforms, msg) -> StaticTransforms:
    """Every transform of a tf2_msgs/TFMessage into `tree` (one without frame names is skipped:
    nothing could join it); returns the tree."""
    for t in msg.transforms:
        try:
            tree.set(t.header.frame_id, t.child_frame_id, transform_matrix(t.transform))
        except ValueError:
            continue
    return tree
