"""`ros2 run ocmpc_planner planner`: closed-loop pushing towards a goal image through the graph.
Plumbing around `ObjectCentricMPC` (CEM over the forward model) and `PushEpisode` (when to plan,
which frame to observe, done / failed), in the model view of the camera images."""
from __future__ import annotations

import time
from functools import partial

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ocmpc_core import qos, topics
from ocmpc_core.image_codec import ImageDecodeError, decode_rgb
from ocmpc_core.model_view import ModelView, ModelViewError, to_view
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    missing_push_subscribers,
    other_push_publisher,
    run_node,
)
from ocmpc_core.pose_messages import msg_to_poses, push_to_msg
from ocmpc_core.push_answer import Outcome, PushAnswer, Verdict
from ocmpc_core.stamps import StampBuffer, seconds
from ocmpc_models.forward_model import ForwardModel
from ocmpc_models.weights_file import resolve_weights

from . import planner_messages as messages
from .background_compile import exit_now_if_compiling
from .episode import ERROR, FAILED, PLANNING, PushEpisode, Report
from .mpc import ObjectCentricMPC, compile_in_background
from .planner_parameters import CEM_RUNTIME, apply_cem_parameter, declare_planner_parameters


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner")
        s = self.settings = declare_planner_parameters(self)
        self.model = ForwardModel.load(resolve_weights(s.forward_model, "ocmpc_planner"))
        self.envelope, self.mpc_config = s.envelope, s.mpc
        # compiled on a thread of its own after the first plan; plans run eager until it is done
        self.gate = compile_in_background(self.model, s.mpc, s.device, start=False)
        self.started_s, self.inputs_since_s = time.perf_counter(), None  # None: first push sent
        self.episode: PushEpisode | None = None
        self.held = False  # planning held until the push executor is back
        # camera frames, and the detections the estimate is checked against, by stamp
        self.frames, self.detections = StampBuffer(10), StampBuffer(10)
        self.camera = CameraSubscription(self, topics.VIEW_INFO)  # frames: segmentation's views
        self.goal_image = self.goal_objects = self.tracked = self.cam = self.goal_xy = None
        self.view: ModelView | None = None  # camera image -> the model's view, set at the start
        self.last_push: dict[str, float] = {}  # its timings, for the status
        self.plan_from_s = 0.0  # stamp of the frame the current plan starts from
        reliable = qos.RELIABLE_QOS
        # pushes last: writers are announced in order, a match on it implies the three before
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.PLANNER_STATUS, reliable)
        self.pub_pred = self.create_publisher(PoseArray, topics.PREDICTED_OBJECTS, reliable)
        self.pub_markers = self.create_publisher(MarkerArray, topics.PLAN_MARKERS, reliable)
        self.pub_keep_out = self.create_publisher(PoseArray, topics.KEEP_OUT, qos.LATCHED_QOS)
        self.pub_push = self.create_publisher(PoseArray, topics.PUSH, reliable)
        keep = lambda name: lambda m: setattr(self, name, m)  # noqa: E731
        store = lambda buffer: lambda m: buffer.put(m.header.stamp, m)  # noqa: E731
        for msg_type, topic, callback, topic_qos in (
            (Image, topics.VIEW_IMAGE, store(self.frames), qos.SENSOR_QOS),
            (Image, topics.GOAL_VIEW_IMAGE, keep("goal_image"), qos.LATCHED_QOS),
            (PoseArray, topics.GOAL_OBJECTS, keep("goal_objects"), qos.LATCHED_QOS),
            (PoseArray, topics.TRACKED_OBJECTS, self._on_tracked, qos.LATEST_QOS),
            (PoseArray, topics.DETECTED_OBJECTS, store(self.detections), reliable),
            (DiagnosticStatus, topics.PUSH_STATUS, self._on_push_status, reliable),
        ):
            self.create_subscription(msg_type, topic, callback, topic_qos)
        self.reset_tracker = self.create_client(Trigger, topics.TRACKER_RESET)
        self.create_timer(0.5, self._watchdog)
        self.runtime_parameters = {n: partial(self._set_cem, n) for n in CEM_RUNTIME}
        NodeDiagnostics(self, lambda: messages.health(self.episode, self.last_push, {
            "the camera": self.camera.ready, "a goal": self.goal_objects is not None,
            "tracked objects": self.tracked is not None}), hardware_id="planner")
        self.get_logger().info(f"planner ready: {self.mpc_config.cem}")

    def _set_cem(self, name: str, value: int) -> str | None:
        controller = self.episode.controller if self.episode is not None else None
        self.settings, why = apply_cem_parameter(self.settings, controller, name, value)
        self.mpc_config = self.settings.mpc
        return why

    def _now(self) -> float:
        return seconds(self.get_clock().now().to_msg())

    def _on_push_status(self, msg: DiagnosticStatus) -> None:
        if (ep := self.episode) is None:
            return
        answer = PushAnswer.from_status(msg)
        if ep.push_answered(answer, self._now()) is Verdict.ANSWERED:
            if answer.outcome is Outcome.REJECTED:
                self.get_logger().error(f"push refused by the executor: {msg.message}; replanning")
        elif ep.last_push_s is not None and not answer.answers(ep.last_push_s):
            self.get_logger().warning(messages.foreign_answer(answer))

    def _on_tracked(self, msg: PoseArray) -> None:
        self.tracked = msg
        if self.episode is None:
            self._try_start()
        elif self.episode.wants(seconds(msg.header.stamp)):
            self._observe_and_plan(msg)

    def _watchdog(self) -> None:
        if self.gate is not None and (news := self.gate.news()):
            self.get_logger().info(news)
        if self.episode is None:
            self._try_start()
        elif self.episode.timed_out(self._now()):
            self.get_logger().warning("no push status in time; replanning from the last estimate")
        elif gone := missing_push_subscribers(self.pub_push, self.settings.push_subscribers):
            if self.episode.give_up_push():  # a killed executor answers nothing: now, not in 30 s
                self.get_logger().warning(f"the push in flight is given up: {gone}")
        elif self.held:  # the executor is back
            self.held = False
            self._plan()

    def _try_start(self) -> None:
        if not self.camera.ready or None in (self.goal_image, self.goal_objects, self.tracked):
            return
        if (frame := self.frames.get(self.tracked.header.stamp)) is None:
            return
        if waiting := missing_push_subscribers(self.pub_push, self.settings.push_subscribers):
            self.get_logger().info(waiting, throttle_duration_sec=10.0)  # no executor yet
            return
        if beside := other_push_publisher(self):  # a second planner, a stray script
            self.get_logger().error(beside, throttle_duration_sec=10.0)
            return
        try:
            camera, size = self.camera.model(), self.model.config.image_size
            self.view, rgb = to_view(camera, decode_rgb(frame), size)
            goal_rgb = to_view(camera, decode_rgb(self.goal_image), size)[1]
        except (ImageDecodeError, ModelViewError) as exc:
            self._report(Report(FAILED, ERROR, f"image rejected: {exc}", 0))
            return
        s, cam = self.settings, self.view.view_camera
        self.inputs_since_s = time.perf_counter()
        mpc = ObjectCentricMPC(self.model, cam, s.envelope, None, s.mpc, s.seed, device=s.device,
                               compile_gate=self.gate)
        self.cam, self.episode = cam, PushEpisode(mpc, s.episode)
        tracked, goal = msg_to_poses(self.tracked)[0], msg_to_poses(self.goal_objects)[0]
        self.goal_xy, self.plan_from_s = goal[:, :2], seconds(self.tracked.header.stamp)
        tracked_px, goal_px = cam.project(tracked), cam.project(goal)
        self._report_and_plan(self.episode.start(rgb, tracked_px, goal_rgb, goal_px))

    def _observe_and_plan(self, msg: PoseArray) -> None:
        self.plan_from_s = seconds(msg.header.stamp)
        if (frame := self.frames.get(msg.header.stamp)) is None:
            return  # its image was dropped; the next tracked estimate will do
        try:
            rgb = self.view.image(decode_rgb(frame))
        except (ImageDecodeError, ModelViewError) as exc:
            self.get_logger().error(f"frame rejected: {exc}; waiting for the next estimate")
            return
        seen = self.detections.get(msg.header.stamp)  # None: no check on this frame
        seen = seen and self.cam.project(msg_to_poses(seen)[0])
        report = self.episode.set_observation(rgb, self.cam.project(msg_to_poses(msg)[0]), seen)
        if report.reinitialised:  # the tracker node starts again from the next detections
            self.reset_tracker.call_async(Trigger.Request())
        self._report_and_plan(report)

    def _report_and_plan(self, report: Report) -> None:
        self._report(report)
        self._plan()

    def _plan(self) -> None:
        if self.episode.phase != PLANNING:
            return
        if waiting := missing_push_subscribers(self.pub_push, self.settings.push_subscribers):
            self.held = True  # the executor left (a crash, a restart): planned once it is back
            self.get_logger().warning(waiting, throttle_duration_sec=10.0)
            return
        outcome = self.episode.plan(self._now())
        if isinstance(outcome, Report):  # step skipped (waits for the next estimate) or the end
            self._report(outcome)
            return
        self.envelope.check(*outcome.push)  # CEM samples inside the envelope: this is a tripwire
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME)
        self.pub_pred.publish(messages.prediction_message(outcome, self.cam, self.mpc_config,
                                                          header))
        self.pub_markers.publish(messages.plan_markers(outcome.push, outcome.record, self.goal_xy,
                                                       header))
        self.last_push = {"image_to_push_ms": 1000 * (seconds(header.stamp) - self.plan_from_s),
                          "plan_ms": outcome.plan_ms,
                          "frames_behind": self.frames.count_newer(self.plan_from_s),
                          "rollout": self.episode.controller.rollout_path,
                          "samples": messages.searched_samples(self.episode.controller)}
        if self.mpc_config.keep_out:  # where they are now, for the executor's check
            self.pub_keep_out.publish(messages.keep_out_message(self.episode.controller, header))
        self.pub_push.publish(push_to_msg(*outcome.push, self.mpc_config.table_z, header))
        self.episode.push_sent(seconds(header.stamp), self._now())
        if self.inputs_since_s is not None:  # the episode's first push
            self.get_logger().info(messages.first_push_line(self.inputs_since_s, self.started_s,
                                                   self.last_push["rollout"]))
            self.inputs_since_s = None

    def _report(self, report: Report) -> None:
        self.pub_status.publish(messages.status_message(report, self.last_push))
        self.get_logger().info(messages.log_line(report))


def main(args=None) -> int:
    return exit_now_if_compiling(run_node(PlannerNode, "planner", args))


if __name__ == "__main__":
    raise SystemExit(main())
