"""The push envelope and the keep-out radius as ROS parameters, declared the same way by the
planner and by any executor node.

Read-only: the envelope is read once at start-up, so a runtime `set` would be accepted by rclpy
and then silently ignored; refusing it says the truth. Set it in a parameters file shared by
planner and executor.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node

from . import qos, topics
from .keep_out import KeepOut
from .node_runtime import float_range
from .pose_messages import msg_to_poses
from .push_envelope import PushEnvelope

NAMES = (
    "workspace_x_min",
    "workspace_x_max",
    "workspace_y_min",
    "workspace_y_max",
    "max_push_length_m",
)


def declare_push_envelope(node: Node, default: PushEnvelope | None = None) -> PushEnvelope:
    """Declare the five envelope parameters on `node` and return the envelope they give (ValueError
    if empty).
    """
    d = default or PushEnvelope()
    for name, value in zip(NAMES[:4], (d.x_min, d.x_max, d.y_min, d.y_max)):
        node.declare_parameter(
            name,
            value,
            float_range(
                f"push envelope {name[10:]} (m, base); read at start", -2.0, 2.0, read_only=True
            ),
        )
    node.declare_parameter(
        "max_push_length_m",
        d.max_length_m,
        float_range("longest allowed push (m); read at start", 0.005, 0.5, read_only=True),
    )
    return PushEnvelope(*(float(node.get_parameter(n).value) for n in NAMES))


def declare_keep_out_radius(node: Node, default: float = 0.07) -> float:
    """The keep-out radius (ocmpc_core.keep_out), shared by the planner and the executors: no
    point of a push's stroke may come closer than this to a keep-out object's centre."""
    node.declare_parameter("keep_out_radius_m", default, float_range(
        "no push may pass closer than this to a keep-out object's centre (m; its bounding "
        "radius + the finger's + a margin); read at start", 0.005, 0.5, read_only=True))
    return float(node.get_parameter("keep_out_radius_m").value)


def object_indices(text: str, what: str) -> tuple[int, ...]:
    """A parameter's comma-separated object indices ("" -> ()); ValueError naming `what`."""
    try:
        indices = tuple(int(t) for t in str(text).replace(" ", "").split(",") if t)
    except ValueError:
        raise ValueError(f"{what} must be comma-separated object indices, got {text!r}") from None
    if any(i < 0 for i in indices):
        raise ValueError(f"{what} must be object indices >= 0, got {text!r}")
    return indices


class KeepOutSubscription:
    """An executor's view of the objects it must not touch: the latest `/ocmpc/keep_out` (the
    planner's estimate, refreshed before each push) with the shared `keep_out_radius_m`.
    `check(start, end)` raises PushRejected for a push that passes too close; without a message
    (no keep-out objects) every push passes. A message in another frame or with non-finite
    centres is logged and leaves the previous zones in place."""

    def __init__(self, node: Node) -> None:
        self.node, self.radius_m = node, declare_keep_out_radius(node)
        self.zones: KeepOut | None = None
        node.create_subscription(PoseArray, topics.KEEP_OUT, self._on_zones, qos.LATCHED_QOS)

    def _on_zones(self, msg: PoseArray) -> None:
        if msg.header.frame_id not in ("", topics.BASE_FRAME):
            self.node.get_logger().error(f"keep-out zones refused: frame '{msg.header.frame_id}'"
                                         f", expected '{topics.BASE_FRAME}'")
            return
        try:
            centres = msg_to_poses(msg)[0][:, :2]  # in the planner's keep_out order
            labels = tuple(f"zone {i} of /{topics.KEEP_OUT}" for i in range(len(centres)))
            self.zones = KeepOut(centres, self.radius_m, labels)
        except ValueError as exc:
            self.node.get_logger().error(f"keep-out zones refused: {exc}")

    def check(self, start_xy: np.ndarray, end_xy: np.ndarray) -> None:
        if self.zones is not None:
            self.zones.check(start_xy, end_xy)
