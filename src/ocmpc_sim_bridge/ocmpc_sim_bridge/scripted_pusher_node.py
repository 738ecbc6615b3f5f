"""`ros2 run ocmpc_sim_bridge scripted_pusher`: drive the cell with a fixed, hand-written push
policy.

The stand-in for the planner until it exists, and a smoke test of the bridge contract: for each of
`n_pushes` steps it pushes one object (round robin) towards the workspace centre, starting behind
it, waits for the push status and the fresh frame, and records it. At the end it writes
`<out_dir>/episode.gif` (frames with the executed pushes drawn) and `<out_dir>/summary.json`, then
exits. It reads ground truth from /sim/object_poses, so it only works against the simulated cell.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    int_range,
    missing_push_subscribers,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import msg_to_poses, push_to_msg
from ocmpc_core.push_answer import PushAnswer, at_or_after
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_core.stamps import seconds

START_BEHIND_M = 0.065  # start this far behind the object's centre: off any object of default size


class ScriptedPusherNode(Node):
    def __init__(self) -> None:
        super().__init__("scripted_pusher")
        self.declare_parameter("n_pushes", 6, int_range("pushes to execute", 1, 1000))
        self.declare_parameter(
            "out_dir", "out/demo", ParameterDescriptor(description="where outputs go")
        )
        self.n_pushes = int(self.get_parameter("n_pushes").value)
        self.out_dir = Path(str(self.get_parameter("out_dir").value))
        self.envelope = PushEnvelope()
        self.image: Image | None = None
        self.camera = CameraSubscription(self)
        self.truth: PoseArray | None = None
        self.status: DiagnosticStatus | None = None
        self.waiting_since: float | None = None  # frame stamp we wait for after a push
        self.frames: list[np.ndarray] = []
        self.records: list[dict] = []
        self.done = False
        subscribe_camera_stream(self, Image, topics.COLOR_IMAGE, self._on_image)
        self.create_subscription(
            PoseArray,
            topics.SIM_OBJECT_POSES,
            lambda m: setattr(self, "truth", m),
            qos.RELIABLE_QOS,
        )
        self.create_subscription(
            DiagnosticStatus, topics.PUSH_STATUS, self._on_status, qos.RELIABLE_QOS
        )
        self.pub_push = self.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
        self.create_timer(0.1, self._step)
        NodeDiagnostics(self)

    def _on_image(self, msg: Image) -> None:
        self.image = msg

    def _on_status(self, msg: DiagnosticStatus) -> None:
        if not self.records or self.status is not None:
            return  # not an answer to our push in flight
        self.status = msg
        self.waiting_since = PushAnswer.from_status(msg).frame_s or 0.0
        self.records[-1]["status"] = msg.message

    def _step(self) -> None:
        if self.done or not self.camera.ready or None in (self.image, self.truth):
            return
        if missing_push_subscribers(self.pub_push, 1):
            return  # no executor has matched the pushes yet
        if self.records and self.status is None:
            return  # push in flight
        if self.waiting_since is not None and not at_or_after(
            min(seconds(self.image.header.stamp), seconds(self.truth.header.stamp)),
            self.waiting_since,
        ):
            return  # the frame after the push has not arrived yet
        self._record_frame()
        if len(self.records) >= self.n_pushes:
            self._finish()
            return
        self._send_push()

    def _record_frame(self) -> None:
        rgb = image_codec.decode_rgb(self.image).copy()
        if self.records:
            cam = self.camera.model()
            last = self.records[-1]
            uv = cam.project([[*last["start"], 0.0], [*last["end"], 0.0]])
            scale = 4
            rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            p0, p1 = (tuple(int(v) for v in (uv[i] + 0.5) * scale) for i in (0, 1))
            cv2.arrowedLine(rgb, p0, p1, (20, 20, 20), 2, tipLength=0.3)
        else:
            rgb = cv2.resize(rgb, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
        self.frames.append(rgb)

    def _send_push(self) -> None:
        xyz, _ = msg_to_poses(self.truth)
        k = len(self.records) % len(xyz)
        centre = xyz[k, :2]
        direction = self.envelope.centre - centre
        norm = np.linalg.norm(direction)
        direction = direction / norm if norm > 1e-6 else np.array([1.0, 0.0])
        start, end = self.envelope.clip(
            centre - START_BEHIND_M * direction,
            centre - START_BEHIND_M * direction + self.envelope.max_length_m * direction,
        )
        self.records.append(
            {
                "object": int(k),
                "start": start.tolist(),
                "end": end.tolist(),
                "poses_before": xyz[:, :2].tolist(),
                "status": None,
            }
        )
        self.status = None
        self.pub_push.publish(
            push_to_msg(
                start,
                end,
                0.0,
                Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            )
        )
        self.get_logger().info(
            f"push {len(self.records)}/{self.n_pushes}: object {k} "
            f"({start[0]:.3f}, {start[1]:.3f}) -> ({end[0]:.3f}, {end[1]:.3f})"
        )

    def _finish(self) -> None:
        import imageio.v2 as imageio

        self.out_dir.mkdir(parents=True, exist_ok=True)
        xyz, _ = msg_to_poses(self.truth)
        for rec, nxt in zip(
            self.records, [r["poses_before"] for r in self.records[1:]] + [xyz[:, :2].tolist()]
        ):
            rec["poses_after"] = nxt
        imageio.mimsave(self.out_dir / "episode.gif", self.frames, duration=0.6, loop=0)
        summary = {
            "pushes": self.records,
            "executed": sum(r["status"] == "done" for r in self.records),
        }
        (self.out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        self.get_logger().info(
            f"wrote {self.out_dir}/episode.gif and summary.json "
            f"({summary['executed']}/{len(self.records)} pushes executed)"
        )
        self.done = True


def main(args=None) -> int:
    return run_node(ScriptedPusherNode, "scripted_pusher", args, until=lambda node: node.done)


if __name__ == "__main__":
    raise SystemExit(main())
