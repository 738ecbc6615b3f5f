"""`ros2 run ocmpc_planner planner`: closed-loop pushing towards a goal image through the ROS 2
graph.

Plumbing around two cores: `ObjectCentricMPC` (CEM over the forward model) and `PushEpisode` (when
to plan, which frame to observe, done / failed). Waits for the goal image, the goal objects, the
tracked objects and the camera; then per step publishes the prediction (for the tracker), the push
and markers, waits for the executor's answer and the first tracked estimate of a later frame, and
reports on /ocmpc/planner/status.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ocmpc_core import image_codec, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.node_runtime import run_node
from ocmpc_core.pose_messages import camera_from_msgs, msg_to_poses, poses_to_msg, push_to_msg
from ocmpc_core.stamps import StampBuffer, seconds, status_stamp
from ocmpc_core.weights_file import resolve_weights

from .episode import ERROR, FAILED, PLANNING, PushEpisode, Report
from .forward_model import ForwardModel
from .mpc import ObjectCentricMPC
from .planner_messages import plan_markers, status_message
from .planner_parameters import declare_planner_parameters


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner")
        s = self.settings = declare_planner_parameters(self)
        self.model = ForwardModel.load(resolve_weights(s.forward_model, "ocmpc_planner"))
        self.envelope, self.mpc_config = s.envelope, s.mpc
        self.episode: PushEpisode | None = None
        self.frames: StampBuffer[Image] = StampBuffer(10)
        self.info = self.camera_pose = self.goal_image = self.goal_objects = self.tracked = None
        self.latency_ms: float | None = None  # camera frame -> push, through the graph (last push)
        self.frames_behind: int | None = (
            None  # frames newer than the planned-from one, at push time
        )
        self.plan_from_s = 0.0
        self.cam, self.goal_xy = (
            None,
            None,
        )  # the model's camera and the goal centres, set at the start
        qos = topics.RELIABLE_QOS
        self.pub_push = self.create_publisher(PoseArray, topics.PUSH, qos)
        self.pub_pred = self.create_publisher(PoseArray, topics.PREDICTED_OBJECTS, qos)
        self.pub_markers = self.create_publisher(MarkerArray, topics.PLAN_MARKERS, qos)
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.PLANNER_STATUS, qos)
        keep = lambda name: lambda m: setattr(self, name, m)  # noqa: E731
        self.create_subscription(
            Image,
            topics.COLOR_IMAGE,
            lambda m: self.frames.put(m.header.stamp, m),
            topics.SENSOR_QOS,
        )
        self.create_subscription(CameraInfo, topics.COLOR_INFO, keep("info"), topics.SENSOR_QOS)
        self.create_subscription(
            PoseStamped, topics.CAMERA_POSE, keep("camera_pose"), topics.LATCHED_QOS
        )
        self.create_subscription(Image, topics.GOAL_IMAGE, keep("goal_image"), qos)
        self.create_subscription(
            PoseArray, topics.GOAL_OBJECTS, keep("goal_objects"), topics.LATCHED_QOS
        )
        self.create_subscription(
            PoseArray, topics.TRACKED_OBJECTS, self._on_tracked, topics.LATEST_QOS
        )
        self.create_subscription(DiagnosticStatus, topics.PUSH_STATUS, self._on_push_status, qos)
        self.create_timer(0.5, self._watchdog)
        self.get_logger().info(f"planner ready: {self.mpc_config.cem}")

    def _now(self) -> float:
        return seconds(self.get_clock().now().to_msg())

    # ---- events --------------------------------------------------------------------------------
    def _on_push_status(self, msg: DiagnosticStatus) -> None:
        if (
            self.episode is not None
            and self.episode.push_answered(status_stamp(msg), self._now())
            and msg.level == DiagnosticStatus.ERROR
        ):
            self.get_logger().error(f"push refused by the executor: {msg.message}; replanning")

    def _on_tracked(self, msg: PoseArray) -> None:
        self.tracked = msg
        if self.episode is None:
            self._try_start()
        elif self.episode.wants(seconds(msg.header.stamp)):
            self._observe_and_plan(msg)

    def _watchdog(self) -> None:
        if self.episode is None:
            self._try_start()
        elif self.episode.timed_out(self._now()):
            self.get_logger().warning(
                "no push status within the timeout; replanning from the latest estimate"
            )

    # ---- the loop ------------------------------------------------------------------------------
    def _try_start(self) -> None:
        if None in (self.info, self.camera_pose, self.goal_image, self.goal_objects, self.tracked):
            return
        frame = self.frames.get(self.tracked.header.stamp)
        if frame is None:
            return
        try:
            rgb, goal_rgb = image_codec.decode_rgb(frame), image_codec.decode_rgb(self.goal_image)
        except ImageDecodeError as exc:
            self._report(Report(FAILED, ERROR, f"image rejected: {exc}", 0))
            return
        mpc = ObjectCentricMPC(
            self.model,
            camera_from_msgs(self.info, self.camera_pose),
            self.envelope,
            None,
            self.mpc_config,
            self.settings.seed,
            device=self.settings.device,
        )
        self.cam, self.episode = mpc.camera, PushEpisode(mpc, self.settings.episode)
        tracked, goal = msg_to_poses(self.tracked)[0], msg_to_poses(self.goal_objects)[0]
        self.goal_xy, self.plan_from_s = goal[:, :2], seconds(self.tracked.header.stamp)
        report = self.episode.start(
            rgb, self.cam.project(tracked), goal_rgb, self.cam.project(goal)
        )
        if report.state != FAILED:
            self.get_logger().info(f"goal received: {len(goal)} object(s); planning")
        self._report_and_plan(report)

    def _observe_and_plan(self, msg: PoseArray) -> None:
        self.plan_from_s = seconds(msg.header.stamp)
        frame = self.frames.get(msg.header.stamp)
        if frame is None:
            return  # its image was dropped; the next tracked estimate will do
        try:
            rgb = image_codec.decode_rgb(frame)
        except ImageDecodeError as exc:
            self.get_logger().error(f"frame rejected: {exc}; waiting for the next estimate")
            return
        self._report_and_plan(
            self.episode.set_observation(rgb, self.cam.project(msg_to_poses(msg)[0]))
        )

    def _report_and_plan(self, report: Report) -> None:
        self._report(report)
        if self.episode.phase != PLANNING:
            return
        outcome = self.episode.plan(self._now())
        if isinstance(outcome, Report):  # step skipped (waits for the next estimate) or the end
            self._report(outcome)
            return
        self.envelope.check(
            *outcome.push
        )  # the planner samples inside the envelope; this is a tripwire
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME)
        plane_z = self.mpc_config.table_z + self.mpc_config.centre_height_m
        self.pub_pred.publish(
            poses_to_msg(self.cam.pixel_to_plane(outcome.predicted_px, plane_z), None, header)
        )
        self.pub_markers.publish(plan_markers(outcome.push, outcome.record, self.goal_xy, header))
        self.latency_ms = 1000 * (seconds(header.stamp) - self.plan_from_s)
        self.frames_behind = self.frames.count_newer(self.plan_from_s)
        self.pub_push.publish(
            push_to_msg(outcome.push[0], outcome.push[1], self.mpc_config.table_z, header)
        )

    def _report(self, report: Report) -> None:
        self.pub_status.publish(status_message(report, self.latency_ms, self.frames_behind))
        d = report.distances_m
        self.get_logger().info(
            f"[{report.state}] {report.message}"
            + (f"; mean distance {np.mean(d):.3f} m" if d is not None else "")
        )


def main(args=None) -> int:
    return run_node(PlannerNode, "planner", args)


if __name__ == "__main__":
    raise SystemExit(main())
