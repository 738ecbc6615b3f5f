"""The push envelope as ROS parameters, declared the same way by the planner and by any executor
node.

Read-only: the envelope is read once at start-up, so a runtime `set` would be accepted by rclpy
and then silently ignored; refusing it says the truth. Set it in a parameters file shared by
planner and executor.
"""

from __future__ import annotations

from rclpy.node import Node

from .node_runtime import float_range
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
