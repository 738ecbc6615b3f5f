"""`ros2 run ocmpc_bringup goal_image capture|publish`: save the arranged table as a goal, and
publish a saved goal to the planner.

    goal_image capture --out goal.png   # after arranging the objects: the next camera frame
    goal_image publish goal.png         # latched on /ocmpc/goal_image until Ctrl-C

`capture` takes the first colour frame that arrives after it starts, with the camera's CameraInfo
and pose (/tf_static), and refuses (exit 1) when no frame arrives within `--timeout` or
the table square the models see is not in that camera's image. It writes goal.png (lossless, as
the camera sent it) and goal.yaml beside it (`goal_file`); on the simulated cell, the objects'
true poses too. `publish` refuses (exit 2) a file it cannot read, or one whose aspect ratio is not
the live camera's (another size of the same aspect is fine: segmentation rescales it), naming the
file; it sends the goal again to each subscriber that matches later (a volatile subscription
misses a sample sent before it matched) and re-publishes on request (/ocmpc/goal_image/republish,
std_srvs/Trigger, with a new stamp: a new goal for every consumer). Extra arguments go to rclpy
(`--ros-args ...`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.model_view import ModelView, ModelViewError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import msg_to_poses
from ocmpc_core.stamps import seconds

from .goal_file import GoalFileError, GoalImage, load_goal, save_goal


class GoalCapture(Node):
    """Keeps the first colour frame stamped after start-up, the camera, and ground truth."""

    def __init__(self) -> None:
        super().__init__("goal_capture")
        self.started_s = self.get_clock().now().nanoseconds * 1e-9
        self.frame: Image | None = None
        self.truth: list[PoseArray] = []
        self.camera = CameraSubscription(self)
        subscribe_camera_stream(self, Image, topics.COLOR_IMAGE, self._on_frame)
        self.create_subscription(PoseArray, topics.SIM_OBJECT_POSES,
                                 lambda m: self.truth.append(m), qos.RELIABLE_QOS)

    def _on_frame(self, msg: Image) -> None:
        if self.frame is None and seconds(msg.header.stamp) >= self.started_s:
            self.frame = msg

    def true_poses(self) -> np.ndarray | None:
        """The simulated cell's object poses at the frame's stamp, None on a real cell."""
        stamp = seconds(self.frame.header.stamp)
        near = [m for m in self.truth if abs(seconds(m.header.stamp) - stamp) < 0.02]
        if not near:
            return None
        xyz, yaw = msg_to_poses(near[-1])
        return np.column_stack([xyz, yaw])


def capture(out: Path, timeout_s: float, args: list[str] | None) -> int:
    rclpy.init(args=args)
    node = GoalCapture()
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not (node.frame and node.camera.ready):
            rclpy.spin_once(node, timeout_sec=0.05)
        if node.frame is None or not node.camera.ready:
            missing = ([f"frame on {topics.COLOR_IMAGE}"] if node.frame is None else []) + \
                node.camera.missing()
            print(f"goal_image capture: nothing saved: no {'; no '.join(missing)} within "
                  f"{timeout_s:.0f} s (is the camera driver running, in this ROS domain?)",
                  file=sys.stderr)
            return 1
        end = time.monotonic() + 2.0  # ground truth of that frame, where a simulator sends it
        while (node.count_publishers(topics.SIM_OBJECT_POSES) and time.monotonic() < end
               and node.true_poses() is None):
            rclpy.spin_once(node, timeout_sec=0.05)
        try:
            rgb = image_codec.decode_rgb(node.frame)
            camera = node.camera.model()
            view = ModelView.for_image(camera, rgb.shape[1], rgb.shape[0])
        except (ImageDecodeError, ModelViewError) as exc:
            print(f"goal_image capture: nothing saved: {exc}", file=sys.stderr)
            return 1
        goal = GoalImage(rgb, out, seconds(node.frame.header.stamp), node.frame.header.frame_id,
                         view.camera, node.true_poses())
        png, side = save_goal(goal)
        n = _objects_in_view(view.image(rgb), view)
        print(f"goal_image capture: wrote {png} ({rgb.shape[1]}x{rgb.shape[0]}) and {side}; "
              f"{n} object(s) in the table square (saturation segmentation)"
              + ("" if goal.true_poses is None else ", with the simulator's true poses"))
        if n == 0:
            print("goal_image capture: warning: no objects found; is the table lit and in view?",
                  file=sys.stderr)
        return 0
    except GoalFileError as exc:
        print(f"goal_image capture: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _objects_in_view(view_rgb: np.ndarray, view: ModelView) -> int:
    from ocmpc_perception.segmentation import SegmentationConfig, detect_objects

    return len(detect_objects(view_rgb, SegmentationConfig(method="saturation"), None,
                              view.view_camera))


class GoalImagePublisher(Node):
    """Publishes one goal file latched once the live camera confirms its aspect ratio."""

    def __init__(self, goal: GoalImage, wait_camera_s: float) -> None:
        super().__init__("goal_image")
        self.goal, self.wait_camera_s = goal, wait_camera_s
        self.started = time.monotonic()
        self.msg: Image | None = None
        self.matched = 0  # subscriptions matched when the goal was last sent
        self.refusal: str | None = None
        self.camera = CameraSubscription(self)
        self.pub = self.create_publisher(Image, topics.GOAL_IMAGE, qos.LATCHED_QOS)
        self.create_service(Trigger, topics.GOAL_IMAGE_REPUBLISH, self._on_republish)
        self.create_timer(0.1, self._check_camera)
        NodeDiagnostics(self, self._health)

    def _health(self):
        if self.msg is None:
            return DiagnosticStatus.WARN, "checking the goal against the live camera", {}
        return DiagnosticStatus.OK, f"publishing {self.goal.path}", {}

    def _check_camera(self) -> None:
        if self.refusal is not None:
            return
        if self.msg is not None:
            # latched for subscribers that ask for it (transient local); sent again, same stamp,
            # whenever another subscriber matched, for the volatile ones (segmentation's, so it
            # takes goals from any publisher) that would miss a sample sent before they matched
            matched = self.pub.get_subscription_count()
            if matched > self.matched:
                self.pub.publish(self.msg)
            self.matched = matched
            return
        h, w = self.goal.rgb.shape[:2]
        if not self.camera.ready:
            if time.monotonic() - self.started > self.wait_camera_s:
                self.refusal = (f"{self.goal.path}: no {'; no '.join(self.camera.missing())} "
                                f"within {self.wait_camera_s:.0f} s to check the image against "
                                "(is the camera driver running?)")
            return
        try:
            ModelView.for_image(self.camera.model(), w, h)
        except ModelViewError as exc:
            self.refusal = f"{self.goal.path}: refused: {exc}"
            return
        header = Header(frame_id=self.goal.frame_id or topics.CAMERA_FRAME)
        self.msg = image_codec.encode(self.goal.rgb, "rgb8", header)
        self._publish()
        self.get_logger().info(f"goal {self.goal.path} ({w}x{h}) published latched on "
                               f"{topics.GOAL_IMAGE}; {topics.GOAL_IMAGE_REPUBLISH} sends it "
                               "again")

    def _publish(self) -> None:
        self.msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(self.msg)
        self.matched = self.pub.get_subscription_count()

    def _on_republish(self, request, response):
        if self.msg is None:
            response.success, response.message = False, "not published yet (checking the camera)"
        else:
            self._publish()
            response.success, response.message = True, f"{self.goal.path} published again"
        return response


def publish(path: Path, wait_camera_s: float, args: list[str] | None) -> int:
    try:
        goal = load_goal(path)
    except GoalFileError as exc:
        print(f"goal_image publish: {exc}", file=sys.stderr)
        return 2
    refused: list[str] = []

    def refused_yet(node: GoalImagePublisher) -> bool:
        if node.refusal is not None:
            refused.append(node.refusal)
        return bool(refused)

    code = run_node(lambda: GoalImagePublisher(goal, wait_camera_s), "goal_image", args,
                    until=refused_yet)
    if refused:
        print(f"goal_image publish: {refused[0]}", file=sys.stderr)
        return 2
    return code


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ours, ros = argv, None
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ours, ros = argv[:i], ["goal_image", *argv[i:]]
    ap = argparse.ArgumentParser(prog="goal_image", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    cap = sub.add_parser("capture", help="save the next camera frame as the goal")
    cap.add_argument("--out", type=Path, default=Path("goal.png"), help="PNG path (goal.png)")
    cap.add_argument("--timeout", type=float, default=10.0,
                     help="seconds to wait for a frame and the camera (10)")
    pub = sub.add_parser("publish", help="publish a saved goal on /ocmpc/goal_image")
    pub.add_argument("file", type=Path, help="goal PNG (its .yaml beside it is optional)")
    pub.add_argument("--wait-camera", type=float, default=30.0,
                     help="seconds to wait for the live camera to check the image against (30)")
    a = ap.parse_args(ours)
    if a.command == "capture":
        return capture(a.out, a.timeout, ros)
    return publish(a.file, a.wait_camera, ros)


if __name__ == "__main__":
    raise SystemExit(main())
