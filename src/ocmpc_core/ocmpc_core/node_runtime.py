"""How every ocmpc node starts, declares ranged parameters, and stops (the Jazzy `main()` idiom).

`run_node` turns a bad parameter at start-up into one clear logged line and exit code 2 instead of
a traceback, and always destroys the node and shuts the context down on Ctrl-C / SIGINT.
"""

from __future__ import annotations

import copy
import sys
import time
from typing import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from . import qos, topics
from .camera_model import CameraModel
from .pose_messages import add_tf_message
from .push_answer import PUSH_TIMEOUT_S
from .static_transforms import StaticTransforms, TransformLookupError


def int_range(description: str, lo: int, hi: int) -> ParameterDescriptor:
    """Descriptor of an integer parameter in [lo, hi]; out-of-range values are refused by rclpy."""
    return ParameterDescriptor(
        description=description, integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)]
    )


def float_range(
    description: str, lo: float, hi: float, read_only: bool = False
) -> ParameterDescriptor:
    """Descriptor of a float parameter in [lo, hi]; out-of-range values are refused by rclpy."""
    return ParameterDescriptor(
        description=description,
        read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)],
    )


def run_node(
    make_node: Callable[[], Node],
    name: str,
    args: list[str] | None = None,
    until: Callable[[Node], bool] | None = None,
) -> int:
    """Create the node and spin it (until `until(node)` is true, if given); return the exit
    code.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        guard_parameters(node, getattr(node, "runtime_parameters", {}))
        if until is None:
            rclpy.spin(node)
        else:
            while rclpy.ok() and not until(node):
                rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterException, ValueError) as exc:
        if node is not None:  # a running node keeps serving on bad input; this is start-up only
            raise
        print(f"[{name}] invalid configuration: {exc}", file=sys.stderr)
        return 2
    except RuntimeError:  # rclpy's RCLError: SIGINT shut the context down while spin waited
        if node is None or rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


# applied by rclpy itself at runtime
ALWAYS_SETTABLE = ("use_sim_time",)


def guard_parameters(node: Node, applied: dict[str, Callable[[object], str | None]]) -> None:
    """Runtime parameter sets (`ros2 param set`, a parameter client): a parameter in `applied`
    is handed to its function, which applies it or returns why it cannot; every other one was
    read at start-up only, so a set is refused with that reason instead of being accepted and
    silently ignored. Ranges are checked by rclpy from each descriptor first (`int_range`,
    `float_range`). `run_node` installs this for every node (`node.runtime_parameters`)."""
    def on_set(params):
        for param in params:
            if param.name not in applied and param.name not in ALWAYS_SETTABLE:
                return SetParametersResult(successful=False, reason=(
                    f"{param.name} is read-only while {node.get_name()} runs (read at start-up): "
                    f"restart it with -p {param.name}:=..."))
        for param in params:
            if param.name in applied and (why := applied[param.name](param.value)):
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def declare_torch_threads(node: Node, default: int) -> int:
    """`torch_threads`: intra-op threads for this node's torch work, set now (0: torch's own
    choice, one per core). Nodes of one graph share the cores: two torch nodes each spinning
    one thread per core slowed some plans to 1 s on a 2-core machine."""
    node.declare_parameter(
        "torch_threads", default, int_range("torch intra-op threads (0: one per core)", 0, 256)
    )
    threads = int(node.get_parameter("torch_threads").value)
    if threads:
        import torch  # only the nodes that run models pay for the import

        torch.set_num_threads(threads)
    return threads


def declare_push_subscribers(node: Node, default: int, who: str) -> int:
    """`push_subscribers`: a node that sends pushes sends none until this many subscriptions
    have matched its /ocmpc/push publisher (`who`: which they are, for the description).
    Discovery between processes started together takes seconds, a push ~0.1 s."""
    node.declare_parameter("push_subscribers", default, int_range(
        f"push only once this many subscriptions matched {topics.PUSH}: {who} (0: no wait)",
        0, 64))
    return int(node.get_parameter("push_subscribers").value)


def missing_push_subscribers(publisher, wanted: int) -> str | None:
    """None once `wanted` subscriptions have matched `publisher` (DDS matching, not discovery),
    else the line saying what a pusher waits for."""
    matched = publisher.get_subscription_count()
    if matched >= wanted:
        return None
    return (f"waiting for the push executor: {matched} of {wanted} subscription(s) on "
            f"{topics.PUSH} matched (parameter push_subscribers)")


UNNAMED = "(a node discovery has not named yet)"


def push_publishers(node: Node) -> list[str]:
    """The full names of the nodes that publish on the push topic, as DDS reports them (rclpy's
    message info names no publisher, so a push cannot say who sent it). An endpoint discovered
    before its node's name (rmw reports `_NODE_NAME_UNKNOWN_` for a moment) counts as a node of
    its own: it is not known to be the planner."""
    topic = topics.resolved(topics.PUSH, node.get_namespace())
    infos = node.get_publishers_info_by_topic(topic)
    named = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos
             if i.node_name != "_NODE_NAME_UNKNOWN_"}
    return sorted(named) + [UNNAMED] * sum(i.node_name == "_NODE_NAME_UNKNOWN_" for i in infos)


def other_push_publisher(node: Node) -> str | None:
    """Why a pusher must not start: another node publishes pushes too (one planner at a time);
    None when none does."""
    me = f"{node.get_namespace().rstrip('/')}/{node.get_name()}"
    if others := [n for n in push_publishers(node) if n != me]:
        return (f"not pushing: {', '.join(others)} also publish{'es' if len(others) == 1 else ''}"
                f" on {topics.resolved(topics.PUSH, node.get_namespace())} (one planner at a "
                "time: stop it first)")
    return None


def declare_push_timeout(node: Node, on_timeout: str) -> float:
    """`push_timeout_s`: how long a node waits for a push's /ocmpc/push/status before it does
    `on_timeout` (its own decision); one default and range for every node that waits."""
    node.declare_parameter("push_timeout_s", PUSH_TIMEOUT_S, float_range(
        f"no status for a push this long (s): {on_timeout}", 0.5, 600.0))
    return float(node.get_parameter("push_timeout_s").value)


CAMERA_STREAMS = (topics.COLOR_IMAGE, topics.DEPTH_IMAGE, topics.COLOR_INFO, topics.DEPTH_INFO)


def subscribe_camera_stream(node: Node, msg_type, topic: str, callback):
    """A subscription to a camera driver's stream (images, CameraInfo) with the graph's sensor
    QoS, which a parameter file may override per topic for drivers that publish otherwise, e.g.
    `qos_overrides./camera/color/image_raw.subscription.reliability: best_effort` (rclpy's
    QoSOverridingOptions: history, depth, reliability; read at start-up)."""
    options = None
    if topic in CAMERA_STREAMS:
        options = QoSOverridingOptions.with_default_policies()
    # a copy: rclpy writes the overrides into the profile it is given, which would carry one
    # topic's override to every later subscription sharing qos.SENSOR_QOS
    return node.create_subscription(msg_type, topic, callback, copy.copy(qos.SENSOR_QOS),
                                    qos_overriding_options=options)


def declare_camera_frames(node: Node) -> tuple[str, str]:
    """`base_frame` and `camera_frame`, the two ends of the camera's pose on /tf_static; declared
    once per node however many cameras it subscribes."""
    if not node.has_parameter("base_frame"):
        node.declare_parameter("base_frame", topics.BASE_FRAME, ParameterDescriptor(
            description="the robot's base frame: pushes, objects and the camera pose are in it",
            read_only=True))
        node.declare_parameter("camera_frame", "", ParameterDescriptor(
            description="the camera's optical frame on /tf_static; empty: the frame_id of each "
                        "CameraInfo", read_only=True))
    return (str(node.get_parameter("base_frame").value),
            str(node.get_parameter("camera_frame").value))


class CameraSubscription:
    """A camera's CameraInfo (the colour camera's, or `info_topic`: the model view's) and its
    optical frame's pose in `base_frame`, looked up over every static transform on /tf_static (a
    calibration's base -> camera_link joined with a driver's camera_link -> optical frame).

    `model()` is the camera model of the newest CameraInfo, None until its frame is in the tree;
    `missing()` names what is not there yet.
    """

    def __init__(self, node: Node, info_topic: str = topics.COLOR_INFO) -> None:
        self.base_frame, self.camera_frame = declare_camera_frames(node)
        self.info_topic = info_topic
        self.info: CameraInfo | None = None
        self.transforms = StaticTransforms()
        self._pose: tuple[str, np.ndarray] | None = None  # (optical frame, T_base_camera) cached
        subscribe_camera_stream(node, CameraInfo, info_topic, self._on_info)
        node.create_subscription(TFMessage, topics.TF_STATIC, self._on_tf, qos.TF_STATIC_QOS)

    def _on_info(self, msg: CameraInfo) -> None:
        self.info = msg

    def _on_tf(self, msg: TFMessage) -> None:
        add_tf_message(self.transforms, msg)
        self._pose = None

    def optical_frame(self) -> str:
        return self.camera_frame or (self.info.header.frame_id if self.info else "")

    def pose(self) -> np.ndarray:
        """T_base_camera; TransformLookupError naming the frames when it is not known (yet)."""
        frame = self.optical_frame()
        if self._pose is None or self._pose[0] != frame:
            if not frame:
                raise TransformLookupError(
                    f"the CameraInfo on {self.info_topic} names no frame_id (set camera_frame)")
            self._pose = frame, self.transforms.lookup(self.base_frame, frame)
        return self._pose[1]

    def missing(self) -> list[str]:
        """What the camera model still waits for, one phrase each (empty once `ready`)."""
        out = [] if self.info is not None else [f"CameraInfo on {self.info_topic}"]
        if self.info is not None and not self.optical_frame():
            out.append(f"a frame_id in the CameraInfo on {self.info_topic} (or set camera_frame)")
        elif self.optical_frame():
            try:
                self.pose()
            except TransformLookupError as exc:
                out.append(f"the camera pose {self.base_frame} -> {self.optical_frame()} on "
                           f"{topics.TF_STATIC} ({exc})")
        elif not self.transforms.frames():
            out.append(f"the camera pose on {topics.TF_STATIC}")
        return out

    @property
    def ready(self) -> bool:
        return not self.missing()

    def model(self) -> CameraModel | None:
        return CameraModel.from_camera_info(self.info, self.pose()) if self.ready else None


# what a node says about its health: level (DiagnosticStatus.OK / WARN / ERROR), message, values
Health = tuple[bytes, str, dict[str, object]]


class NodeDiagnostics:
    """This node's health on /diagnostics (diagnostic_msgs/DiagnosticArray) every `period_s`, as
    ROS 2 tools expect it (rqt_robot_monitor, Foxglove, diagnostic_aggregator): one status named
    after the node (its namespace included), with `hardware_id` and the level, message and key
    values that `report()` gives (default: OK, "running"). A report that raises is published as
    ERROR naming the exception; the node keeps serving."""

    def __init__(self, node: Node, report: Callable[[], Health] | None = None,
                 hardware_id: str = "", period_s: float = 0.5) -> None:
        self.node, self.report, self.hardware_id = node, report, hardware_id
        self.pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.RELIABLE_QOS)
        node.create_timer(period_s, self.publish)

    def publish(self) -> None:
        try:
            level, message, values = self.report() if self.report else (
                DiagnosticStatus.OK, "running", {})
        except Exception as exc:  # noqa: BLE001 - a broken report must not stop the node
            level, message, values = DiagnosticStatus.ERROR, f"health report failed: {exc!r}", {}
        status = DiagnosticStatus(
            level=level, name=self.node.get_fully_qualified_name().lstrip("/"), message=message,
            hardware_id=self.hardware_id,
            values=[KeyValue(key=k, value=_value_text(v)) for k, v in values.items()])
        stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(DiagnosticArray(header=Header(stamp=stamp), status=[status]))


def _value_text(value: object) -> str:
    return f"{value:.3f}" if isinstance(value, float) else str(value)


class StreamWatch:
    """When a stream (camera frames, joint states) last delivered, by this process's monotonic
    clock (a sender's stamps may come from another clock); its health for NodeDiagnostics."""

    def __init__(self, what: str, stale_s: float) -> None:
        self.what, self.stale_s = what, stale_s
        self.last: float | None = None

    def tick(self) -> None:
        self.last = time.monotonic()

    def age_s(self) -> float | None:
        return None if self.last is None else time.monotonic() - self.last

    def health(self, ok_message: str) -> tuple[bytes, str]:
        age = self.age_s()
        if age is None:
            return DiagnosticStatus.WARN, f"waiting for {self.what}"
        if age > self.stale_s:
            return DiagnosticStatus.WARN, f"no {self.what} for {age:.1f} s (stalled?)"
        return DiagnosticStatus.OK, ok_message
