"""`ros2 run ocmpc_perception segmentation`: camera frames -> object centres; a goal image -> goal
objects.

Every colour frame is segmented together with the depth frame of the same stamp; the detections
are put in a stable order by appearance (ids fixed by the first non-empty frame;
/ocmpc/perception/reset forgets them) and published on /ocmpc/objects/detected, one pose per
object id (NaN position: that object was not seen). A goal image on /ocmpc/goal_image is
segmented by colour only and published on /ocmpc/goal/objects in the same id order
(`goal_match`); a goal where an object on the table has no goal object, or a goal object matches
none on the table, is refused with a status naming them. /ocmpc/goal/match_image draws the match
on the current view (objects, their goals, arrows), on each goal and then once per
`match_image_period_s`. The models' view of every frame (and of the goal image) goes out on
/ocmpc/view/* (and /ocmpc/goal/view_image) with the same stamp: the one place camera images are
cut to the models' input. Bad frames are logged and skipped; the node keeps serving.
"""

from __future__ import annotations

import zlib

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.model_view import ModelView, ModelViewError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    StreamWatch,
    float_range,
    int_range,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import poses_to_msg
from ocmpc_core.stamps import seconds

from .goal_match import GoalMatch, draw_goal_match, match_goal
from .segmentation import (
    METHODS,
    AppearanceRegistry,
    Detection,
    SegmentationConfig,
    detect_objects,
)


class SegmentationNode(Node):
    def __init__(self) -> None:
        super().__init__("segmentation")
        d = SegmentationConfig()
        self.declare_parameter(
            "method",
            d.method,
            ParameterDescriptor(
                description=f"how object pixels are found in camera frames: {', '.join(METHODS)}"
            ),
        )
        self.declare_parameter(
            "goal_method",
            "saturation",
            ParameterDescriptor(
                description="how object pixels are found in goal images (no depth there): "
                "saturation, reference, learned"
            ),
        )
        self.declare_parameter(
            "segmentation_model",
            "segmenter",
            ParameterDescriptor(
                description="U-Net weights for method 'learned': a path stem or a name in "
                "share/ocmpc_perception/models"
            ),
        )
        self.declare_parameter(
            "reference_image",
            "",
            ParameterDescriptor(
                description="PNG of the empty table (methods 'reference'); empty: none"
            ),
        )
        self.declare_parameter(
            "saturation_min", d.saturation_min, int_range("HSV saturation threshold", 0, 255)
        )
        self.declare_parameter(
            "height_min_m", d.height_min_m, float_range("height above the table (m)", 0.0, 0.5)
        )
        self.declare_parameter("height_max_m", d.height_max_m, float_range(
            "with depth: a component this high above the table is the robot (m; 0: off)", 0.0, 2.0)
        )
        self.declare_parameter(
            "min_area_px", d.min_area_px, int_range("smallest object (px)", 1, 100000)
        )
        self.declare_parameter(
            "table_z", 0.0, float_range("table plane height in base (m)", -2.0, 2.0)
        )
        self.declare_parameter(
            "sync_tolerance_s",
            0.005,
            float_range("colour and depth frames this close in time are one frame", 0.0, 1.0),
        )
        self.declare_parameter("match_image_period_s", 1.0, float_range(
            f"re-draw {topics.GOAL_MATCH_IMAGE} on frames this far apart (0: on goals only)",
            0.0, 3600.0))
        self.declare_parameter("frame_timeout_s", 1.0, float_range(
            f"no frame this long: WARN on {topics.DIAGNOSTICS} (a stalled camera)", 0.1, 60.0))
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.match_period_s = float(p("match_image_period_s"))
        self.config = SegmentationConfig(
            method=p("method"),
            saturation_min=p("saturation_min"),
            height_min_m=p("height_min_m"),
            height_max_m=p("height_max_m"),
            min_area_px=p("min_area_px"),
        )
        self.goal_config = SegmentationConfig(
            method=p("goal_method"),
            saturation_min=p("saturation_min"),
            min_area_px=p("min_area_px"),
        )
        if self.goal_config.method == "depth":
            raise ValueError("goal_method cannot be 'depth': goal images carry no depth")
        self.reference = None
        if p("reference_image"):
            import cv2

            img = cv2.imread(str(p("reference_image")), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"reference_image '{p('reference_image')}' cannot be read")
            self.reference = img[:, :, ::-1].copy()
        self.learned = None
        if "learned" in (self.config.method, self.goal_config.method):
            from ocmpc_models.unet_segmenter import UNetSegmenter
            from ocmpc_models.weights_file import resolve_weights

            self.learned = UNetSegmenter.load(
                resolve_weights(str(p("segmentation_model")), "ocmpc_perception")
            )
        self.table_z = float(p("table_z"))
        self.sync_tol = float(p("sync_tolerance_s"))
        self.registry = AppearanceRegistry()
        self.camera = CameraSubscription(self)
        self.depths: list[Image] = []  # recent depth frames, waiting for their colour frame
        self.colours: list[Image] = []  # recent colour frames, waiting for their depth frame
        self.pending_goal: Image | None = None
        self.goal_key: tuple | None = None  # the goal image last answered
        # objects in the previous frame: a change is reported once
        self.last_count: int | None = None
        # the goal being served (its objects and match) and the newest view + detections by id,
        # for the match picture
        self.goal: tuple[list[Detection], GoalMatch] | None = None
        self.last_frame: tuple[np.ndarray, list[Detection | None]] | None = None
        self.match_drawn_s = -np.inf
        self.pub_detected = self.create_publisher(
            PoseArray, topics.DETECTED_OBJECTS, qos.RELIABLE_QOS
        )
        self.pub_goal = self.create_publisher(PoseArray, topics.GOAL_OBJECTS, qos.LATCHED_QOS)
        self.pub_view = self.create_publisher(Image, topics.VIEW_IMAGE, qos.SENSOR_QOS)
        self.pub_view_info = self.create_publisher(CameraInfo, topics.VIEW_INFO, qos.SENSOR_QOS)
        self.pub_goal_view = self.create_publisher(
            Image, topics.GOAL_VIEW_IMAGE, qos.LATCHED_QOS
        )
        self.pub_match = self.create_publisher(
            Image, topics.GOAL_MATCH_IMAGE, qos.LATCHED_QOS
        )
        self.pub_status = self.create_publisher(
            DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS
        )
        subscribe_camera_stream(self, Image, topics.COLOR_IMAGE, self._on_color)
        subscribe_camera_stream(self, Image, topics.DEPTH_IMAGE, self._on_depth)
        self.create_subscription(Image, topics.GOAL_IMAGE, self._on_goal, qos.RELIABLE_QOS)
        self.create_service(Trigger, topics.PERCEPTION_RESET, self._on_reset)
        self.frames_seen = StreamWatch(f"camera frames on {topics.COLOR_IMAGE}",
                                       float(p("frame_timeout_s")))
        NodeDiagnostics(self, self._health, hardware_id="camera")
        self.get_logger().info(
            f"segmentation ready: method {self.config.method}, goal method "
            f"{self.goal_config.method}"
        )

    # ---- helpers -------------------------------------------------------------------------------
    def _status(self, level: bytes, message: str) -> None:
        log = self.get_logger()
        if level == DiagnosticStatus.ERROR:  # one call site per severity (an rclpy rule)
            log.error(message)
        elif level == DiagnosticStatus.WARN:
            log.warning(message)
        else:
            log.info(message)
        self.pub_status.publish(
            DiagnosticStatus(level=level, name="segmentation", message=message)
        )

    def _view(self, width: int, height: int, what: str) -> ModelView | None:
        """The model view of an image of this size from the camera; None (with a status) if not."""
        if not self.camera.ready:
            return None
        try:
            return ModelView.for_image(self.camera.model(), width, height)
        except ModelViewError as exc:
            self._status(DiagnosticStatus.ERROR, f"{what} rejected: {exc}")
            return None

    def _reference_view(self, view: ModelView) -> np.ndarray | None:
        ref = self.reference
        if ref is None or ref.shape[:2] == (view.size, view.size):
            return ref
        return (
            view.image(ref) if ref.shape[:2] == (view.camera.height, view.camera.width) else None
        )

    def _publish(self, pub, dets: list[Detection | None], stamp) -> None:
        xyz = np.array([d.point if d is not None else np.full(3, np.nan) for d in dets]).reshape(
            -1, 3
        )
        pub.publish(poses_to_msg(xyz, None, Header(stamp=stamp, frame_id=topics.BASE_FRAME)))

    # ---- callbacks -----------------------------------------------------------------------------
    def _on_reset(self, request, response):
        self.registry.reset()
        self.goal_key = None  # the next goal is matched to the new ids
        response.success, response.message = (
            True,
            "object ids forgotten; the next frame defines them",
        )
        return response

    def _take(self, queue: list[Image], stamp) -> Image | None:
        for i, m in enumerate(queue):
            if abs(seconds(m.header.stamp) - seconds(stamp)) <= self.sync_tol:
                return queue.pop(i)
        return None

    def _on_depth(self, msg: Image) -> None:
        colour = self._take(self.colours, msg.header.stamp)
        if colour is not None:
            self._process(colour, msg)
        else:
            self.depths = (self.depths + [msg])[-5:]

    def _health(self):
        level, message = self.frames_seen.health(f"{self.last_count or 0} object(s) detected")
        if level == DiagnosticStatus.OK and (missing := self.camera.missing()):
            level, message = DiagnosticStatus.WARN, f"waiting for {'; '.join(missing)}"
        age = self.frames_seen.age_s()
        goal = "none" if self.goal_key is None else ("served" if self.goal else "refused")
        return level, message, {"frame_age_s": -1.0 if age is None else age,
                                "objects": self.last_count or 0, "goal": goal}

    def _on_color(self, msg: Image) -> None:
        self.frames_seen.tick()
        depth = self._take(self.depths, msg.header.stamp)
        if depth is not None:
            self._process(msg, depth)
            return
        newest_depth = max((seconds(d.header.stamp) for d in self.depths), default=None)
        if self.config.method != "depth" and (
            newest_depth is None or newest_depth < seconds(msg.header.stamp) - 1.0
        ):
            self._process(msg, None)  # no depth stream: colour alone will do
        else:
            self.colours = (self.colours + [msg])[-5:]  # its depth frame is probably on the way

    def _decode(self, msg: Image, what: str) -> np.ndarray | None:
        try:
            return image_codec.decode_rgb(msg)
        except ImageDecodeError as exc:
            self._status(DiagnosticStatus.ERROR, f"{what} rejected: {exc}")
            return None

    def _process(self, msg: Image, depth_msg: Image | None) -> None:
        rgb = self._decode(msg, "colour frame")
        if rgb is None:
            return
        if missing := self.camera.missing():
            self.get_logger().warning(f"waiting for {'; '.join(missing)}",
                                      throttle_duration_sec=5.0)
            return
        view = self._view(rgb.shape[1], rgb.shape[0], "colour frame")
        if view is None:
            return
        view_rgb = view.image(rgb)  # the frame as the models see it, for tracker and planner
        # the view is in the optical frame the camera model was looked up for (a frame whose
        # own frame_id is empty or wrong must not leave the tracker and planner without a pose)
        header = Header(stamp=msg.header.stamp, frame_id=self.camera.optical_frame())
        self.pub_view.publish(image_codec.encode(view_rgb, "rgb8", header))
        info = view.view_camera.camera_info_fields()
        self.pub_view_info.publish(CameraInfo(header=header, **info))
        depth = None
        if depth_msg is not None:
            try:
                depth = image_codec.decode_depth_m(depth_msg)
                if depth.shape != rgb.shape[:2]:
                    self._status(
                        DiagnosticStatus.WARN,
                        f"depth {depth.shape} does not match colour {rgb.shape[:2]}; ignored",
                    )
                    depth = None
            except ImageDecodeError as exc:
                self._status(DiagnosticStatus.ERROR, f"depth frame rejected: {exc}")
        try:
            dets = detect_objects(
                view_rgb,
                self.config,
                None if depth is None else view.depth(depth),
                view.view_camera,
                self._reference_view(view),
                self.table_z,
                self.learned,
            )
        except ValueError as exc:  # e.g. method 'depth' before depth or extrinsics arrived
            self._status(DiagnosticStatus.WARN, f"frame skipped: {exc}")
            return
        ordered = self.registry.assign(dets)
        if len(dets) != self.last_count:
            known = self.registry.reference
            if not dets:
                self._status(
                    DiagnosticStatus.WARN,
                    "no objects on the table: every known object published as not seen (NaN)",
                )
            elif known is not None and len(dets) != len(known):
                self._status(
                    DiagnosticStatus.WARN,
                    f"{len(dets)} object(s) detected, {len(known)} known "
                    "(touching, occluded or out of view?)",
                )
            else:
                self._status(DiagnosticStatus.OK, f"{len(dets)} object(s) detected")
            self.last_count = len(dets)
        self._publish(self.pub_detected, ordered, msg.header.stamp)
        self.last_frame = (view_rgb, ordered)
        now_s = seconds(msg.header.stamp)
        if self.goal is not None and self.match_period_s > 0 and (
            now_s - self.match_drawn_s >= self.match_period_s
        ):
            self._draw_match(msg.header, *self.goal)
        if self.pending_goal is not None and self.registry.reference is not None:
            goal, self.pending_goal = self.pending_goal, None
            self._on_goal(goal)

    def _on_goal(self, msg: Image) -> None:
        # a goal publisher may repeat the same image for late subscribers: answered once
        key = (seconds(msg.header.stamp), msg.width, msg.height, zlib.crc32(msg.data))
        if key == self.goal_key:
            return
        rgb = self._decode(msg, "goal image")
        if rgb is None:
            return
        if self.registry.reference is None or not self.camera.ready:
            self.pending_goal = msg
            self._status(
                DiagnosticStatus.WARN,
                "goal image received before any objects were seen; kept until then",
            )
            return
        view = self._view(rgb.shape[1], rgb.shape[0], "goal image")
        if view is None:
            return
        view_rgb = view.image(rgb)
        try:
            goal = detect_objects(
                view_rgb,
                self.goal_config,
                None,
                view.view_camera,
                self._reference_view(view),
                self.table_z,
                self.learned,
            )
        except ValueError as exc:
            self._status(DiagnosticStatus.ERROR, f"goal refused: {exc}")
            return
        table = self.registry.reference
        match = match_goal(table, goal)
        self.goal_key = key
        self._draw_match(msg.header, goal, match)
        problems = match.problems(table, goal)
        self.goal = (goal, match) if match.usable else None  # a refused goal: picture only
        if not match.usable:
            self._status(DiagnosticStatus.ERROR, (
                f"goal refused: the goal shows {len(goal)} object(s), the table {len(table)}: "
                + "; ".join(problems)))
            return
        self.pub_goal_view.publish(image_codec.encode(view_rgb, "rgb8", msg.header))
        self._publish(self.pub_goal, [goal[i] for i in match.goal_of], msg.header.stamp)
        if problems:
            self._status(DiagnosticStatus.WARN, f"goal with {len(goal)} object(s) published; "
                         + "; ".join(problems))
        else:
            self._status(DiagnosticStatus.OK, f"goal with {len(goal)} object(s) published")

    def _draw_match(self, header: Header, goal: list[Detection], match: GoalMatch) -> None:
        """The goal match on the newest view (the ids' first frame if none came since)."""
        view_rgb, table = self.last_frame
        picture = draw_goal_match(view_rgb, table, goal, match)
        self.pub_match.publish(image_codec.encode(picture, "rgb8", header))
        self.match_drawn_s = seconds(header.stamp)


def main(args=None) -> int:
    return run_node(SegmentationNode, "segmentation", args)


if __name__ == "__main__":
    raise SystemExit(main())
