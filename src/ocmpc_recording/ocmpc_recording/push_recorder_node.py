"""`ros2 run ocmpc_recording push_recorder`: what the graph sees around each push, written into the
project's dataset schema (one HDF5 shard per video of `pushes_per_video` pushes).

Frames are the models' view as segmentation publishes it (/ocmpc/view/*, the same stamps as the
camera), the object centres segmentation found in them (/ocmpc/objects/detected), and the depth
frame of the same stamp cut to the view. Pushes (/ocmpc/push) and their answers
(/ocmpc/push/status) come from whoever pushes: random_pusher, the planner, a person. The shards
train the forward and correction models like `collect`'s (`train_forward --data OUT`). A
restarted recorder with the same `out_dir` and settings goes on after the last complete video.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.envelope_parameters import declare_push_envelope
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.model_view import ModelView, ModelViewError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    declare_push_timeout,
    float_range,
    int_range,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import PushMessageError, msg_to_poses, push_from_msg
from ocmpc_core.push_answer import PushAnswer
from ocmpc_core.stamps import StampBuffer, seconds

from .video_recorder import RecordedFrame, RecordingFolder, VideoRecorder


class PushRecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("push_recorder")
        d = self.declare_parameter
        d("out_dir", "data/recorded", ParameterDescriptor(
            description="dataset folder (created; resumed when it exists)", read_only=True))
        d("pushes_per_video", 10, int_range("pushes per video (one shard each)", 1, 1000))
        d("record_depth", True, ParameterDescriptor(description="store the view's depth too"))
        d("sync_tolerance_s", 0.02, float_range("depth and colour stamps this close match", 0, 1))
        d("table_z", 0.0, float_range("table top height in base (m)", -1.0, 2.0))
        self.envelope = declare_push_envelope(self)
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.per_video = int(p("pushes_per_video"))
        self.record_depth = bool(p("record_depth"))
        self.timeout_s = declare_push_timeout(self, "the video in progress is discarded")
        self.sync_tol = float(p("sync_tolerance_s"))
        self.table_z = float(p("table_z"))
        self.folder = RecordingFolder(str(p("out_dir")), {
            "pushes_per_video": self.per_video, "depth": self.record_depth, "schema_version": 1})
        self.view_camera = CameraSubscription(self, topics.VIEW_INFO)
        self.colour_camera = CameraSubscription(self, topics.COLOR_INFO)
        self.recorder: VideoRecorder | None = None
        self.views: StampBuffer[Image] = StampBuffer(10)
        self.detections: StampBuffer[PoseArray] = StampBuffer(10)
        self.depths: list[Image] = []
        self.pushes_recorded = 0
        self.frames_seen = 0  # complete frames so far: > 0 tells a pusher the recorder is ready
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.RECORDER_STATUS,
                                                qos.RELIABLE_QOS)
        self.create_subscription(Image, topics.VIEW_IMAGE, self._on_view, qos.SENSOR_QOS)
        self.create_subscription(PoseArray, topics.DETECTED_OBJECTS, self._on_detected,
                                 qos.RELIABLE_QOS)
        if self.record_depth:
            subscribe_camera_stream(self, Image, topics.DEPTH_IMAGE, self._on_depth)
        self.create_subscription(PoseArray, topics.PUSH, self._on_push, qos.RELIABLE_QOS)
        self.create_subscription(DiagnosticStatus, topics.PUSH_STATUS, self._on_status,
                                 qos.RELIABLE_QOS)
        self.create_subscription(DiagnosticStatus, topics.RANDOM_PUSHER_STATUS,
                                 self._on_pusher, qos.RELIABLE_QOS)
        self.scene: str | None = None
        self.said_at = 0.0
        self.create_timer(0.5, self._tick)
        NodeDiagnostics(self)
        self.get_logger().info(f"recording into {self.folder.folder} from video "
                               f"{self.folder.next_index} on, {self.per_video} pushes each")

    def _say(self, level: bytes, message: str) -> None:
        self.said_at = time.monotonic()
        if level != DiagnosticStatus.OK:
            self.get_logger().warning(message)
        values = [KeyValue(key="videos", value=str(self.folder.videos)),
                  KeyValue(key="pushes_recorded", value=str(self.pushes_recorded)),
                  KeyValue(key=topics.RECORDER_FRAMES_KEY, value=str(self.frames_seen)),
                  KeyValue(key="video_pushes", value=str(len(self.recorder.pushes)
                                                         if self.recorder else 0))]
        self.pub_status.publish(DiagnosticStatus(level=level, name="push_recorder",
                                                 message=message, values=values))

    # ---- frames: view + detections (+ depth) of one stamp -------------------------------------
    def _on_view(self, msg: Image) -> None:
        self.views.put(msg.header.stamp, msg)
        self._assemble(msg.header.stamp)

    def _on_detected(self, msg: PoseArray) -> None:
        self.detections.put(msg.header.stamp, msg)
        self._assemble(msg.header.stamp)

    def _on_depth(self, msg: Image) -> None:
        self.depths = (self.depths + [msg])[-5:]

    def _assemble(self, stamp) -> None:
        if stamp not in self.views or stamp not in self.detections:
            return
        view_msg, det_msg = self.views.pop(stamp), self.detections.pop(stamp)
        camera = self.view_camera.model()
        if camera is None:
            return
        if self.recorder is None:
            self.recorder = VideoRecorder(self.per_video, camera, self.table_z, self.timeout_s)
        try:
            rgb = image_codec.decode_rgb(view_msg)
            depth = self._view_depth(seconds(stamp)) if self.record_depth else None
        except (ImageDecodeError, ModelViewError) as exc:
            self._say(DiagnosticStatus.ERROR, f"frame not recorded: {exc}")
            return
        if self.record_depth and depth is None:
            return  # its depth frame is missing: the frame is not complete
        xyz, _ = msg_to_poses(det_msg)
        px = camera.project(xyz) if len(xyz) else np.zeros((0, 2))
        frame = RecordedFrame(seconds(stamp), rgb, depth, xyz[:, :2].copy(), px)
        self.frames_seen += 1
        video, reason = self.recorder.frame(frame)
        if reason:
            self._say(DiagnosticStatus.WARN, reason)
        if video is not None:
            self._write(video)

    def _view_depth(self, stamp_s: float) -> np.ndarray | None:
        match = [m for m in self.depths if abs(seconds(m.header.stamp) - stamp_s) <= self.sync_tol]
        if not match or not self.colour_camera.ready:
            return None
        depth = image_codec.decode_depth_m(match[-1])
        view = ModelView.for_image(self.colour_camera.model(), depth.shape[1], depth.shape[0])
        return view.depth(depth)

    def _write(self, video: dict) -> None:
        path = self.folder.write(video, self.recorder.camera, self.table_z,
                                 json.dumps(asdict(self.envelope)), self.colour_camera.model())
        self.pushes_recorded += self.per_video
        self._say(DiagnosticStatus.OK, f"video {path.name} written ({int(video['executed'].sum())}"
                  f"/{self.per_video} pushes executed)")
        self.get_logger().info(f"wrote {path}")

    # ---- pushes and their answers -------------------------------------------------------------
    def _on_push(self, msg: PoseArray) -> None:
        if self.recorder is None:
            self._say(DiagnosticStatus.WARN, "push ignored: no complete frame recorded yet")
            return
        try:
            start, end = push_from_msg(msg)
        except PushMessageError as exc:
            self._say(DiagnosticStatus.ERROR, f"push ignored: {exc}")
            return
        reason = self.recorder.push(seconds(msg.header.stamp), start, end, time.monotonic())
        if reason:
            self._say(DiagnosticStatus.WARN, reason)

    def _on_status(self, msg: DiagnosticStatus) -> None:
        if self.recorder is not None:
            self.recorder.answered(PushAnswer.from_status(msg))

    def _on_pusher(self, msg: DiagnosticStatus) -> None:
        scene = next((kv.value for kv in msg.values if kv.key == topics.SCENE_KEY), None)
        if scene is None or scene == self.scene:
            return
        # the first scene this recorder hears of too: pushes it holds from before (it was
        # restarted mid-scene) cannot be placed against that reset
        lost = self.recorder.discard() if self.recorder else 0
        if lost:
            self._say(DiagnosticStatus.WARN, f"the table was reset mid-video: {lost} pushes lost")
        self.scene = scene

    def _tick(self) -> None:
        if self.recorder is not None and (reason := self.recorder.tick(time.monotonic())):
            self._say(DiagnosticStatus.WARN, reason)
        elif time.monotonic() - self.said_at > 1.0:  # a heartbeat: pushers wait for it
            self._say(DiagnosticStatus.OK, "recording" if self.frames_seen else
                      "waiting for frames (view, detections" +
                      (", depth)" if self.record_depth else ")"))


def main(args=None) -> int:
    # a folder recorded with other settings is a DatasetError (a ValueError): one line, exit 2
    return run_node(PushRecorderNode, "push_recorder", args)


if __name__ == "__main__":
    raise SystemExit(main())
