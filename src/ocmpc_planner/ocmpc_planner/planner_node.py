"""`ros2 run ocmpc_planner planner`: closed-loop pushing towards a goal image through the ROS 2 graph.

Waits for the goal image, the goal objects (segmentation), the tracked objects (tracker) and the camera;
then per step: plan with CEM over the forward model (ObjectCentricMPC), publish the prediction on
/ocmpc/objects/predicted (for the tracker's correction), the push on /ocmpc/push and markers; wait for
the executor's /ocmpc/push/status and the first tracked estimate from a frame after it (older frames are
never used), report distance to the goal on /ocmpc/planner/status, and replan — until every object is
within `success_m` of its goal or `max_steps` pushes were made.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray, PoseStamped
from ocmpc_core import image_codec, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.node_runtime import float_range, int_range, run_node
from ocmpc_core.pose_messages import camera_from_msgs, msg_to_poses, poses_to_msg, push_to_msg
from ocmpc_core.weights_file import resolve_weights
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from .cem import CEMConfig
from ocmpc_core.envelope_parameters import declare_push_envelope
from .forward_model import ForwardModel
from .mpc import MPCConfig, ObjectCentricMPC


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner")
        cem = CEMConfig()
        self.declare_parameter("forward_model", "forward_in", ParameterDescriptor(
            description="forward-model weights: a path stem or a name shipped in share/ocmpc_planner/models"))
        self.declare_parameter("samples", cem.samples, int_range("CEM samples S", 2, 100000))
        self.declare_parameter("elites", cem.elites, int_range("CEM elites K", 1, 10000))
        self.declare_parameter("iterations", cem.iterations, int_range("CEM iterations tau", 1, 100))
        self.declare_parameter("horizon", cem.horizon, int_range("planning horizon H", 1, 50))
        self.declare_parameter("feature_weight", 100.0, float_range("cost weight lambda of features", 0.0, 1e6))
        self.declare_parameter("horizon_cost", MPCConfig.horizon_cost, ParameterDescriptor(
            description="'all_steps' (distance summed over the horizon) or 'final' (the paper's H-th state only)"))
        self.declare_parameter("success_m", 0.02, float_range("every object this close to its goal = done", 0.001, 1.0))
        self.declare_parameter("max_steps", 60, int_range("push budget", 1, 10000))
        self.declare_parameter("seed", 0, int_range("CEM seed", 0, 2**31 - 1))
        self.declare_parameter("device", "cpu", ParameterDescriptor(description="torch device: cpu or cuda[:k]"))
        self.declare_parameter("push_timeout_s", 30.0, float_range("replan if no push status arrives", 1.0, 600.0))
        self.declare_parameter("max_plan_failures", 5, int_range(
            "consecutive plans with non-finite model output before the episode ends as failed", 1, 1000))
        self.envelope = declare_push_envelope(self)
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.model = ForwardModel.load(resolve_weights(str(p("forward_model")), "ocmpc_planner"))
        self.mpc_config = MPCConfig(cem=CEMConfig(samples=p("samples"), elites=p("elites"),
                                                  iterations=p("iterations"), horizon=p("horizon")),
                                    feature_weight=p("feature_weight"), horizon_cost=str(p("horizon_cost")))
        self.success_m, self.max_steps = float(p("success_m")), int(p("max_steps"))
        self.seed, self.push_timeout = int(p("seed")), float(p("push_timeout_s"))
        self.max_plan_failures, self.plan_failures = int(p("max_plan_failures")), 0
        self.device = str(p("device"))
        if self.device.startswith("cuda"):
            import torch
            if not torch.cuda.is_available():
                raise ValueError(f"device '{self.device}' asked for but torch sees no CUDA device")
        self.mpc: ObjectCentricMPC | None = None
        self.frames: OrderedDict = OrderedDict()
        self.info = self.camera_pose = self.goal_image = self.goal_objects = self.tracked = None
        self.state = "waiting"  # waiting -> planning <-> executing -> done / failed
        self.step, self.waiting_for_stamp, self.push_sent_at = 0, None, None
        self.distances: list[float] = []
        self.latencies: list[float] = []
        self.frames_behind: list[int] = []  # frames newer than the planned-from one, at push time
        self.plan_from_stamp = 0.0
        self.pub_push = self.create_publisher(PoseArray, topics.PUSH, topics.RELIABLE_QOS)
        self.pub_pred = self.create_publisher(PoseArray, topics.PREDICTED_OBJECTS, topics.RELIABLE_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, topics.PLAN_MARKERS, topics.RELIABLE_QOS)
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.PLANNER_STATUS, topics.RELIABLE_QOS)
        self.create_subscription(Image, topics.COLOR_IMAGE, self._on_image, topics.SENSOR_QOS)
        self.create_subscription(CameraInfo, topics.COLOR_INFO, lambda m: setattr(self, "info", m), topics.SENSOR_QOS)
        self.create_subscription(PoseStamped, topics.CAMERA_POSE, lambda m: setattr(self, "camera_pose", m),
                                 topics.LATCHED_QOS)
        self.create_subscription(Image, topics.GOAL_IMAGE, lambda m: setattr(self, "goal_image", m), topics.RELIABLE_QOS)
        self.create_subscription(PoseArray, topics.GOAL_OBJECTS, lambda m: setattr(self, "goal_objects", m),
                                 topics.LATCHED_QOS)
        self.create_subscription(PoseArray, topics.TRACKED_OBJECTS, self._on_tracked, topics.LATEST_QOS)
        self.create_subscription(DiagnosticStatus, topics.PUSH_STATUS, self._on_push_status, topics.RELIABLE_QOS)
        self.create_timer(0.5, self._watchdog)
        self.get_logger().info(f"planner ready: {self.mpc_config.cem}")

    # ---- inputs --------------------------------------------------------------------------------
    def _on_image(self, msg: Image) -> None:
        self.frames[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = msg
        while len(self.frames) > 10:
            self.frames.popitem(last=False)

    def _on_push_status(self, msg: DiagnosticStatus) -> None:
        if self.state != "executing":
            return
        values = {kv.key: kv.value for kv in msg.values}
        if msg.level == DiagnosticStatus.ERROR:
            self.get_logger().error(f"push refused by the executor: {msg.message}; replanning")
        self.waiting_for_stamp = float(values.get("frame_stamp", "0")) if "frame_stamp" in values else \
            _t(self.get_clock().now().to_msg())
        self.state = "observing"

    def _on_tracked(self, msg: PoseArray) -> None:
        self.tracked = msg
        if self.state == "waiting":
            self._try_start()
        elif self.state == "observing" and _t(msg.header.stamp) + 1e-6 >= self.waiting_for_stamp:
            self._observe_and_plan(msg)

    def _watchdog(self) -> None:
        if self.state == "waiting":
            self._try_start()
        elif self.state == "executing" and self.push_sent_at is not None and \
                _t(self.get_clock().now().to_msg()) - self.push_sent_at > self.push_timeout:
            self.get_logger().warning("no push status within the timeout; replanning from the latest estimate")
            self.state, self.waiting_for_stamp = "observing", self.push_sent_at

    # ---- the loop ------------------------------------------------------------------------------
    def _frame_for(self, stamp):
        return self.frames.get((stamp.sec, stamp.nanosec))

    def _try_start(self) -> None:
        if None in (self.info, self.camera_pose, self.goal_image, self.goal_objects, self.tracked):
            return
        frame = self._frame_for(self.tracked.header.stamp)
        if frame is None:
            return
        try:
            rgb, goal_rgb = image_codec.decode_rgb(frame), image_codec.decode_rgb(self.goal_image)
        except ImageDecodeError as exc:
            self._status(DiagnosticStatus.ERROR, "failed", f"image rejected: {exc}")
            return
        cam = camera_from_msgs(self.info, self.camera_pose)
        tracked, _ = msg_to_poses(self.tracked)
        goal, _ = msg_to_poses(self.goal_objects)
        if len(goal) != len(tracked) or not np.isfinite(goal).all() or not np.isfinite(tracked).all():
            self._status(DiagnosticStatus.ERROR, "failed",
                         f"goal has {len(goal)} object(s), the scene {len(tracked)}; not starting")
            self.state = "failed"
            return
        self.mpc = ObjectCentricMPC(self.model, cam, self.envelope, None, self.mpc_config, self.seed,
                                    device=self.device)
        self.cam = self.mpc.camera
        self.goal_xy = goal[:, :2]
        self.mpc.start(rgb, self.cam.project(tracked), goal_rgb, self.cam.project(goal))
        self.get_logger().info(f"goal received: {len(goal)} object(s); planning")
        self.plan_from_stamp = _t(self.tracked.header.stamp)
        self._report(tracked)
        self._plan()

    def _observe_and_plan(self, msg: PoseArray) -> None:
        self.plan_from_stamp = _t(msg.header.stamp)
        frame = self._frame_for(msg.header.stamp)
        if frame is None:
            return  # its image was dropped; the next tracked estimate will do
        tracked, _ = msg_to_poses(msg)
        try:
            rgb = image_codec.decode_rgb(frame)
        except ImageDecodeError as exc:
            self.get_logger().error(f"frame rejected: {exc}; waiting for the next estimate")
            return
        self.mpc.set_observation(rgb, self.cam.project(tracked))
        if self._report(tracked):
            return
        self._plan()

    def _report(self, tracked: np.ndarray) -> bool:
        d = np.linalg.norm(tracked[:, :2] - self.goal_xy, axis=1)
        self.distances.append(float(d.mean()))
        if d.max() < self.success_m:
            self.state = "done"
            self._status(DiagnosticStatus.OK, "done", f"every object within {self.success_m} m of its goal", d)
            return True
        if self.step >= self.max_steps:
            self.state = "failed"
            self._status(DiagnosticStatus.WARN, "failed", f"push budget of {self.max_steps} used", d)
            return True
        self._status(DiagnosticStatus.OK, "running", f"step {self.step}", d)
        return False

    def _plan(self) -> None:
        try:
            push, predicted_px, record = self.mpc.plan()
            finite = bool(np.isfinite(push).all() and np.isfinite(predicted_px).all())
        except RuntimeError as exc:  # CEM: every sampled sequence had a non-finite cost
            finite, reason = False, str(exc)
        else:
            reason = "plan or prediction not finite"
        if not finite:
            self.plan_failures += 1
            if self.plan_failures >= self.max_plan_failures:
                self.state = "failed"
                self._status(DiagnosticStatus.ERROR, "failed", f"model output not finite in {self.plan_failures} "
                             f"plans in a row ({reason}); nothing published, episode ended")
                return
            self._status(DiagnosticStatus.ERROR, "planning", f"{reason}; step skipped, nothing published, "
                         f"replanning from the next estimate ({self.plan_failures}/{self.max_plan_failures})")
            self.state, self.waiting_for_stamp = "observing", _t(self.get_clock().now().to_msg())
            return
        self.plan_failures = 0
        self.envelope.check(*push)  # the planner samples inside the envelope; this is a tripwire
        stamp = self.get_clock().now().to_msg()
        header = Header(stamp=stamp, frame_id=topics.BASE_FRAME)
        pred_xyz = self.cam.pixel_to_plane(predicted_px, self.mpc.config.table_z + self.mpc.config.centre_height_m)
        self.pub_pred.publish(poses_to_msg(pred_xyz, None, header))
        self._publish_markers(push, record, header)
        self.step += 1
        self.state, self.push_sent_at = "executing", _t(stamp)
        latency_ms = 1000 * (_t(stamp) - self.plan_from_stamp)  # camera frame -> push, through the graph
        self.latencies.append(latency_ms)
        self.frames_behind.append(sum(1 for k in self.frames if k[0] + k[1] * 1e-9 > self.plan_from_stamp + 1e-6))
        self.pub_push.publish(push_to_msg(push[0], push[1], self.mpc.config.table_z, header))

    def _status(self, level: bytes, state: str, message: str, distances: np.ndarray | None = None) -> None:
        values = [KeyValue(key="state", value=state), KeyValue(key="step", value=str(self.step))]
        if self.latencies:
            values.append(KeyValue(key="image_to_push_ms", value=f"{self.latencies[-1]:.1f}"))
            values.append(KeyValue(key="frames_behind", value=str(self.frames_behind[-1])))
        if distances is not None:
            values += [KeyValue(key="mean_distance_m", value=f"{float(np.mean(distances)):.4f}"),
                       KeyValue(key="max_distance_m", value=f"{float(np.max(distances)):.4f}")]
        self.pub_status.publish(DiagnosticStatus(level=level, name="planner", message=message, values=values))
        self.get_logger().info(f"[{state}] {message}" + (f"; mean distance {np.mean(distances):.3f} m"
                                                          if distances is not None else ""))

    def _publish_markers(self, push: np.ndarray, record, header: Header) -> None:
        markers = [Marker(header=header, action=Marker.DELETEALL)]

        def arrow(i: int, ns: str, start, end, rgba, width: float) -> Marker:
            m = Marker(header=header, ns=ns, id=i, type=Marker.ARROW, action=Marker.ADD)
            m.points = [Point(x=float(start[0]), y=float(start[1]), z=0.01), Point(x=float(end[0]), y=float(end[1]), z=0.01)]
            m.scale.x, m.scale.y, m.scale.z = width, 2 * width, 2 * width
            m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
            return m

        last = record.history[-1]
        for i, k in enumerate(last["elites"]):
            markers.append(arrow(i, "elites", *last["samples"][k][0], (0.1, 0.8, 0.1, 0.6), 0.002))
        for i, seq in enumerate(last["samples"][:50]):
            markers.append(arrow(i, "samples", *seq[0], (0.2, 0.3, 0.9, 0.25), 0.001))
        markers.append(arrow(0, "chosen_push", push[0], push[1], (0.9, 0.1, 0.1, 1.0), 0.005))
        for i, g in enumerate(self.goal_xy):
            m = Marker(header=header, ns="goal", id=i, type=Marker.SPHERE, action=Marker.ADD)
            m.pose.position = Point(x=float(g[0]), y=float(g[1]), z=0.02)
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 0.02
            m.color = ColorRGBA(r=1.0, g=0.8, b=0.0, a=0.8)
            markers.append(m)
        self.pub_markers.publish(MarkerArray(markers=markers))


def main(args=None) -> int:
    return run_node(PlannerNode, "planner", args)


if __name__ == "__main__":
    raise SystemExit(main())
