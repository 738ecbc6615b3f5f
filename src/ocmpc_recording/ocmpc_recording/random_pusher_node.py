"""`ros2 run ocmpc_recording random_pusher`: random pushes through objects (the paper's appendix
A), over topics, against whatever executor listens on /ocmpc/push.

On each fresh depth frame (registered to colour, with its camera_info and the camera pose on
/tf_static) the objects are what stands above the table; one push through one of them is published,
its /ocmpc/push/status awaited, then the first frame from the status' `frame_stamp` on (the arm has
parked) is the next decision's. With fewer than `min_objects` (an empty table) or more than
`max_objects` objects it waits and says so on its status. With `reset_service` it resets the table
every `reset_every` answered pushes (the sim's /sim/reset) and counts the resets on its status
(`scene`), which push_recorder reads to start a new video. It exits after `pushes` pushes. Run
push_recorder beside it to keep what the pushes did.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.envelope_parameters import declare_push_envelope
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.model_view import ModelView, ModelViewError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    declare_push_subscribers,
    declare_push_timeout,
    float_range,
    int_range,
    missing_push_subscribers,
    other_push_publisher,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import push_to_msg
from ocmpc_core.push_answer import PendingPush, PushAnswer, Verdict, at_or_after
from ocmpc_core.stamps import seconds

from .appendix_a import appendix_a_push, depth_object_mask

RESET_SETTLE_S = 1.0  # frames of the last push's outcome stream this long before a reset


class RandomPusherNode(Node):
    def __init__(self) -> None:
        super().__init__("random_pusher")
        d = self.declare_parameter
        d("pushes", 300, int_range("pushes to send before exiting", 1, 1_000_000))
        d("min_push_length_m", 0.02, float_range("shortest stroke (m)", 0.0, 0.5))
        d("min_objects", 1, int_range("fewer objects: wait (an empty table)", 1, 20))
        d("max_objects", 4, int_range("more objects: wait", 1, 20))
        d("object_height_m", 0.01,
          float_range("taller than this above the table: object", 0.002, 0.2))
        d("robot_height_m", 0.1, float_range("a component this tall is the robot", 0.02, 2.0))
        d("clearance_m", 0.02, float_range("start at least this far off every object", 0.0, 0.1))
        d("settle_s", 0.5, float_range("after a push, decide on frames this much later (s): "
                                       "objects at rest, a recorder has seen the outcome", 0, 30))
        d("table_z", 0.0, float_range("table top height in base (m)", -1.0, 2.0))
        d("seed", 0, int_range("random seed", 0, 2**31 - 1))
        d("reset_service", "", ParameterDescriptor(
            description="std_srvs/Trigger that resets the table (sim: /sim/reset); '' none"))
        d("wait_for_recorder", True, ParameterDescriptor(
            description="push only once a push_recorder reports frames (nothing goes unrecorded)"))
        d("reset_every", 0, int_range("answered pushes between resets (0: never)", 0, 100000))
        self.envelope = declare_push_envelope(self)
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.budget = int(p("pushes"))
        self.min_length = float(p("min_push_length_m"))
        self.count_range = (int(p("min_objects")), int(p("max_objects")))
        self.heights = (float(p("object_height_m")), float(p("robot_height_m")))
        self.clearance_m = float(p("clearance_m"))
        self.pending = PendingPush(declare_push_timeout(self, "counted unanswered, go on"))
        self.settle_s = float(p("settle_s"))
        self.table_z = float(p("table_z"))
        self.rng = np.random.default_rng(int(p("seed")))
        self.recorder_ready = not p("wait_for_recorder")
        self.push_subscribers = declare_push_subscribers(self, 2, "the executor, push_recorder")
        self.reset_every = int(p("reset_every"))
        self.reset = None
        if p("reset_service") and self.reset_every:
            self.reset = self.create_client(Trigger, str(p("reset_service")))
        self.reset_call = None  # the reset in progress (a future)
        self.reset_due = False
        self.scene = 0  # resets so far: announced on the status, so a recorder can cut its video
        if self.count_range[0] > self.count_range[1]:
            raise ValueError(f"min_objects {self.count_range[0]} > max_objects "
                             f"{self.count_range[1]}")
        if self.min_length >= self.envelope.max_length_m:
            raise ValueError(f"min_push_length_m {self.min_length} must be below the envelope's "
                             f"max_push_length_m {self.envelope.max_length_m}")
        self.camera = CameraSubscription(self, topics.DEPTH_INFO)
        self.view: ModelView | None = None
        self.view_key: tuple | None = None
        self.depth: Image | None = None
        self.after_s = -np.inf  # decide only on frames from here on
        # the push in flight (times: time.monotonic())
        self.counts = {"sent": 0, "done": 0, "not executed": 0, "rejected": 0, "unanswered": 0}
        self.finished = False
        self.pub_push = self.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.RANDOM_PUSHER_STATUS,
                                                qos.RELIABLE_QOS)
        subscribe_camera_stream(self, Image, topics.DEPTH_IMAGE, self._on_depth)
        self.create_subscription(DiagnosticStatus, topics.PUSH_STATUS, self._on_status,
                                 qos.RELIABLE_QOS)
        self.create_subscription(DiagnosticStatus, topics.RECORDER_STATUS, self._on_recorder,
                                 qos.RELIABLE_QOS)
        self.create_timer(0.1, self._step)
        NodeDiagnostics(self, lambda: (DiagnosticStatus.OK, "finished" if self.finished else
                                        f"{self.counts['sent']} push(es) sent", dict(self.counts)))
        self.get_logger().info(f"random pusher ready: {self.budget} pushes")

    def _say(self, level: bytes, message: str) -> None:
        if level != DiagnosticStatus.OK:
            self.get_logger().warning(message, throttle_duration_sec=10.0)
        values = [KeyValue(key=k.replace(" ", "_"), value=str(v)) for k, v in self.counts.items()]
        values.append(KeyValue(key=topics.SCENE_KEY, value=str(self.scene)))
        self.pub_status.publish(DiagnosticStatus(level=level, name="random_pusher",
                                                 message=message, values=values))

    def _on_recorder(self, msg: DiagnosticStatus) -> None:
        frames = next((kv.value for kv in msg.values if kv.key == topics.RECORDER_FRAMES_KEY), "0")
        self.recorder_ready = self.recorder_ready or frames not in ("", "0")

    def _on_depth(self, msg: Image) -> None:
        self.depth = msg

    def _on_status(self, msg: DiagnosticStatus) -> None:
        answer = PushAnswer.from_status(msg)
        if answer.push_s is None or self.pending.offer(answer, time.monotonic()) \
                is not Verdict.ANSWERED:
            return  # an answer to someone else's push
        self.counts[answer.outcome.value] += 1
        self.after_s = answer.observe_from(self._depth_s()) + self.settle_s
        self.pending.clear()
        self._maybe_due()

    def _maybe_due(self) -> None:
        answered = sum(self.counts[k] for k in ("done", "not executed", "rejected", "unanswered"))
        self.reset_due = self.reset is not None and answered % self.reset_every == 0

    def _resetting(self) -> bool:
        """A reset is due, under way (True) or just finished: frames from then on show the new
        table. It waits `RESET_SETTLE_S` of frames after the last push (so a recorder sees the
        after-frame), then announces the new scene on the status, then calls the service."""
        if self.reset_due:
            if self._depth_s() < self.after_s + RESET_SETTLE_S:
                return True
            self.reset_due = False
            self.scene += 1
            self._say(DiagnosticStatus.OK, f"resetting the table (scene {self.scene})")
            self.reset_call = self.reset.call_async(Trigger.Request())
            return True
        if self.reset_call is None:
            return False
        if not self.reset_call.done():
            return True
        result, self.reset_call = self.reset_call.result(), None
        if result is None or not result.success:
            self._say(DiagnosticStatus.ERROR, f"table reset failed: "
                      f"{getattr(result, 'message', 'no answer')}")
        self.after_s = seconds(self.get_clock().now().to_msg()) + self.settle_s
        return True

    def _depth_s(self) -> float:
        return seconds(self.depth.header.stamp) if self.depth is not None else -np.inf

    def _step(self) -> None:
        if self.finished:
            return
        if self.pending.in_flight:
            if self.pending.expired(time.monotonic()):
                self.counts["unanswered"] += 1
                self._say(DiagnosticStatus.WARN, f"no status for the push within "
                          f"{self.pending.timeout_s:.0f} s; going on")
                self.after_s = np.nextafter(self._depth_s(), np.inf)  # a later frame
                self.pending.clear()
                self._maybe_due()
            return
        if self._resetting():
            return
        if self.counts["sent"] >= self.budget:
            self.finished = True
            self._say(DiagnosticStatus.OK, f"finished: {self.counts}")
            self.get_logger().info(f"finished: {self.counts}")
            return
        if not self.recorder_ready:
            self._say(DiagnosticStatus.WARN, "waiting for push_recorder to see frames "
                      "(wait_for_recorder:=false pushes without it)")
            return
        if waiting := missing_push_subscribers(self.pub_push, self.push_subscribers):
            self._say(DiagnosticStatus.WARN, waiting)
            return
        if beside := other_push_publisher(self):  # the planner still running, a second pusher
            self._say(DiagnosticStatus.ERROR, beside)
            return
        if self.depth is None or not at_or_after(self._depth_s(), self.after_s) \
                or not self.camera.ready:
            return
        msg, self.depth = self.depth, None  # each frame is looked at once
        try:
            depth = image_codec.decode_depth_m(msg)
            camera = self.camera.model()
            key = (camera.width, camera.height, camera.K.tobytes(), camera.T_base_camera.tobytes())
            if self.view is None or self.view_key != key:
                self.view, self.view_key = ModelView.for_camera(camera, table_z=self.table_z), key
            view_depth, view_cam = self.view.depth(depth), self.view.view_camera
        except (ImageDecodeError, ModelViewError, ValueError) as exc:
            self._say(DiagnosticStatus.ERROR, f"depth frame rejected: {exc}")
            return
        mask, n = depth_object_mask(view_depth, view_cam, self.table_z, *self.heights)
        lo, hi = self.count_range
        if not lo <= n <= hi:
            self._say(DiagnosticStatus.WARN, f"waiting: {n} object(s) on the table, need "
                      f"{lo} to {hi}")
            return
        clearance_px = int(np.ceil(self.clearance_m / view_cam.metres_per_pixel(self.table_z)))
        push = appendix_a_push(mask, view_depth, view_cam, self.envelope, self.rng,
                               self.min_length, self.envelope.max_length_m, clearance_px)
        if push is None:
            self._say(DiagnosticStatus.WARN, "no free start found around the objects; next frame")
            return
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME)
        out = push_to_msg(push[0], push[1], self.table_z, header)
        self.pub_push.publish(out)
        self.pending.sent(seconds(out.header.stamp), time.monotonic())
        self.counts["sent"] += 1
        self._say(DiagnosticStatus.OK, f"push {self.counts['sent']}/{self.budget} sent")


def main(args=None) -> int:
    return run_node(RandomPusherNode, "random_pusher", args, until=lambda node: node.finished)


if __name__ == "__main__":
    raise SystemExit(main())
