"""`ros2 run ocmpc_perception tracker`: object identities and centres across pushes, closed loop.

Initialises from the first detection in which every object is seen, then, for every detection
message, takes the matching frame of the models' view (/ocmpc/view/*, cut by segmentation; any
camera image of the view's aspect works too, remapped), the planner's latest prediction
(/ocmpc/objects/predicted, used once), applies the correction model and associates with the
detections; publishes /ocmpc/objects/tracked (PoseArray in `base`, index = object id) and
explains unusual objects on /ocmpc/perception/status. While a push is under way (prediction sent,
no /ocmpc/push/status yet) no frame is used: the arm is in them (`push_window.py`).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.model_view import MODEL_SIZE, ModelView, ModelViewError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    StreamWatch,
    declare_push_timeout,
    declare_torch_threads,
    float_range,
    run_node,
)
from ocmpc_core.pose_messages import msg_to_poses, poses_to_msg
from ocmpc_core.push_answer import PushAnswer
from ocmpc_core.stamps import StampBuffer, seconds
from ocmpc_models.correction_model import CorrectionModel
from ocmpc_models.weights_file import WeightsError, resolve_weights

from .push_window import PushWindow
from .tracker import ObjectTracker, TrackerConfig


class TrackerNode(Node):
    def __init__(self) -> None:
        super().__init__("tracker")
        self.declare_parameter(
            "correction_model",
            "correction",
            ParameterDescriptor(
                description="correction weights: a path stem, or a name shipped in "
                "share/ocmpc_perception/models; "
                "empty: no correction"
            ),
        )
        self.declare_parameter(
            "gate_px", 10.0, float_range("snap to a detection this close (px)", 0.0, 100.0)
        )
        self.declare_parameter(
            "associate",
            False,
            ParameterDescriptor(
                description="also snap estimates to segmentation detections (off: prediction -> "
                "correction only, as "
                "benchmarked; on: needed when nobody publishes predictions, e.g. the scripted "
                "pusher)"
            ),
        )
        self.declare_parameter(
            "object_height_m",
            0.035,
            float_range("centres lie this high above the table", 0.0, 0.5),
        )
        self.declare_parameter("disagreement_warn_m", 0.02, float_range(
            "warn when an estimate is this far from its nearest detection (m)", 0.0, 1.0))
        self.declare_parameter(
            "table_z", 0.0, float_range("table plane height in base (m)", -2.0, 2.0)
        )
        push_timeout_s = declare_push_timeout(self, "track again from the next frame anyway")
        declare_torch_threads(self, 1)  # one small CNN per frame; leaves the cores to the planner
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        correction = None
        if p("correction_model"):
            try:
                stem = resolve_weights(str(p("correction_model")), "ocmpc_perception")
                correction = CorrectionModel.load(stem)
                self.get_logger().info(f"correction model {stem}")
            except WeightsError as exc:
                self.get_logger().warning(f"running without correction: {exc}")
        self.size = correction.config.image_size if correction is not None else MODEL_SIZE
        self.tracker = ObjectTracker(
            correction, TrackerConfig(gate_px=p("gate_px"), associate=p("associate"))
        )
        self.disagreement_warn_m = float(p("disagreement_warn_m"))
        self.plane_z = float(p("table_z")) + float(p("object_height_m"))
        self.frames: StampBuffer[Image] = StampBuffer(10)
        self.early: StampBuffer[PoseArray] = StampBuffer(
            5
        )  # detections that arrived before their frame
        self.window = PushWindow(push_timeout_s)
        self.held: deque[PoseArray] = deque(maxlen=5)  # detections of frames skipped in a push
        self.camera = CameraSubscription(self, topics.VIEW_INFO)
        self.pub = self.create_publisher(PoseArray, topics.TRACKED_OBJECTS, qos.RELIABLE_QOS)
        self.pub_status = self.create_publisher(
            DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS
        )
        self.create_subscription(Image, topics.VIEW_IMAGE, self._on_image, qos.SENSOR_QOS)
        self.create_subscription(
            PoseArray, topics.DETECTED_OBJECTS, self._on_detected, qos.LATEST_QOS
        )
        self.create_subscription(
            PoseArray, topics.PREDICTED_OBJECTS, self._on_prediction, qos.RELIABLE_QOS
        )
        self.create_subscription(
            DiagnosticStatus, topics.PUSH_STATUS, self._on_push_status, qos.RELIABLE_QOS
        )
        self.create_service(Trigger, topics.TRACKER_RESET, self._on_reset)
        self.views_seen = StreamWatch(f"views on {topics.VIEW_IMAGE}", 2.0)
        self.warnings: list[str] = []  # the last tracking step's
        NodeDiagnostics(self, self._health, hardware_id="camera")

    def _health(self):
        tracking = self.tracker.initialised
        level, message = self.views_seen.health(
            ("tracking" if tracking else "waiting for a full detection to track from")
            + (f"; {'; '.join(self.warnings)}" if self.warnings else ""))
        if level == DiagnosticStatus.OK and (self.warnings or not tracking):
            level = DiagnosticStatus.WARN
        age = self.views_seen.age_s()
        return level, message, {"frame_age_s": -1.0 if age is None else age,
                                "holding_for_push": self.window.holding}

    def _on_reset(self, request, response):
        self.tracker = ObjectTracker(self.tracker.correction, self.tracker.config)
        response.success, response.message = (
            True,
            "tracker will start again from the next full detection",
        )
        return response

    def _now(self) -> float:
        return seconds(self.get_clock().now().to_msg())

    def _on_prediction(self, msg: PoseArray) -> None:
        self.window.push_sent(seconds(msg.header.stamp), msg_to_poses(msg)[0], self._now())

    def _on_push_status(self, msg: DiagnosticStatus) -> None:
        self.window.answered(PushAnswer.from_status(msg), self._now())
        if not self.window.holding:  # the frame the status names may have come before it
            held, self.held = list(self.held), deque(maxlen=self.held.maxlen)
            for detections in held:
                self._on_detected(detections, replay=True)

    def _on_image(self, msg: Image) -> None:
        self.views_seen.tick()
        self.frames.put(msg.header.stamp, msg)
        early = self.early.pop(msg.header.stamp)
        if early is not None:  # its detections came first (they travel a different path)
            self._on_detected(early)

    def _on_detected(self, msg: PoseArray, replay: bool = False) -> None:
        frame = self.frames.get(msg.header.stamp)
        if frame is None:  # not here yet, or dropped (best-effort images): wait a little for it
            self.early.put(msg.header.stamp, msg)
            return
        if not self.camera.ready:
            return  # the camera is unknown yet
        try:
            rgb = image_codec.decode_rgb(frame)
        except ImageDecodeError as exc:
            self.get_logger().error(f"frame rejected: {exc}")
            return
        try:
            view = ModelView.for_image(self.camera.model(), rgb.shape[1], rgb.shape[0], self.size)
        except ModelViewError as exc:
            self.get_logger().error(f"frame rejected: {exc}", throttle_duration_sec=2.0)
            return
        cam, rgb = view.view_camera, view.image(rgb)
        xyz, _ = msg_to_poses(msg)
        detected_px = cam.project(xyz) if len(xyz) else np.zeros((0, 2))
        if not self.tracker.initialised:
            if len(detected_px) and np.isfinite(detected_px).all():
                state = self.tracker.initialise(rgb, detected_px)
                self.get_logger().info(f"tracking {len(detected_px)} object(s)")
            else:
                return
        else:
            use, predicted = self.window.frame(seconds(msg.header.stamp), self._now())
            if not use:  # a push is under way: the arm is in this frame
                if not replay:
                    self.held.append(msg)
                return
            predicted_px = cam.project(predicted) if predicted is not None else None
            try:
                state = self.tracker.update(rgb, predicted_px, detected_px)
            except ValueError as exc:
                self.get_logger().error(f"tracking step skipped: {exc}")
                return
            self.warnings = list(state.warnings)
            if state.warnings:
                self.get_logger().warning("; ".join(state.warnings), throttle_duration_sec=2.0)
        points = cam.pixel_to_plane(state.b, self.plane_z)
        self.pub.publish(
            poses_to_msg(points, None, Header(stamp=msg.header.stamp, frame_id=topics.BASE_FRAME))
        )
        gap = state.disagreement_px
        gap_m = None if gap is None else gap * cam.metres_per_pixel(self.plane_z)
        disagrees = gap_m is not None and np.nanmax(gap_m, initial=0.0) > self.disagreement_warn_m
        if disagrees or any(s in ("unmatched", "out_of_view") for s in state.status):
            warnings = list(state.warnings)
            values = [KeyValue(key=f"object_{i}", value=s) for i, s in enumerate(state.status)]
            if gap_m is not None:
                values += [KeyValue(key=f"object_{i}_disagreement_m", value=f"{g:.4f}")
                           for i, g in enumerate(gap_m)]
            if disagrees:
                k = int(np.nanargmax(gap_m))
                warnings.append(f"estimate and detections disagree: object {k}, {gap_m[k]:.3f} m")
            self.pub_status.publish(DiagnosticStatus(
                level=DiagnosticStatus.WARN, name="tracker", message="; ".join(warnings),
                values=values))

def main(args=None) -> int:
    return run_node(TrackerNode, "tracker", args)


if __name__ == "__main__":
    raise SystemExit(main())
