"""`ros2 run ocmpc_bringup live_view`: the cell live in Foxglove (desktop or browser) over the
Foxglove WebSocket protocol (foxglove-sdk), so the viewing machine needs no ROS install:
open `ws://<host>:8765` in Foxglove, then docs/foxglove_layout.json.

Every topic of the graph (`topics.GRAPH_TOPICS`: detections, tracked and predicted objects, goal,
plan markers, statuses, joint states, /tf_static, every node's /diagnostics, ...) is relayed as it
came off the wire (CDR, with its ROS 2 message definition as the schema), so Foxglove's own
panels read them as ROS messages; the colour camera goes out as JPEG
(`camera/color/image_raw/compressed`, sensor_msgs/CompressedImage) at most every
`image_period_s`, the raw Kinect frames and depth not at all (1-2 MB each). The newest message of
each latched topic is sent again when a client subscribes; while a client stays, a latched topic
is relayed again only when it says something new (`LatchedThrottle`: the goal image republished
with a new stamp is not, a redrawn match image at most every `latched_period_s`), so a browser on
another machine is not sent a qhd goal image every second. On a real cell with an apt install,
`foxglove_bridge` does the same job for every topic.
"""

from __future__ import annotations

import time

import cv2
import foxglove
from diagnostic_msgs.msg import DiagnosticStatus
from foxglove.websocket import ServerListener
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, Image

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.node_runtime import (
    NodeDiagnostics,
    float_range,
    int_range,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_recording.episode_bag import message_class, message_definition

from .latched_throttle import LatchedThrottle

NOT_RELAYED = (topics.COLOR_IMAGE, topics.DEPTH_IMAGE)  # Kinect-size frames: JPEG instead / none
COMPRESSED = f"{topics.COLOR_IMAGE}/compressed"


def _qos(topic: str, latched: bool):
    if topic == topics.TF_STATIC:
        return qos.TF_STATIC_QOS
    return qos.LATCHED_QOS if latched else qos.RELIABLE_QOS


class _Listener(ServerListener):
    """The server's callbacks; the SDK's base class answers the ones the view does not use (a
    listener without them logged an AttributeError per channel at every client disconnect)."""

    def __init__(self, on_subscribe) -> None:
        self._on_subscribe = on_subscribe

    def on_subscribe(self, client, channel) -> None:
        self._on_subscribe(channel)


def _starts_with_header(msgtype: str) -> bool:
    fields = message_class(msgtype).get_fields_and_field_types()
    return next(iter(fields.values()), None) == "std_msgs/Header"


class LiveViewNode(Node):
    def __init__(self) -> None:
        super().__init__("live_view")
        d = self.declare_parameter
        d("host", "127.0.0.1", ParameterDescriptor(
            description="address the WebSocket server binds (0.0.0.0: every interface, for a "
                        "browser on another machine)", read_only=True))
        d("port", 8765, int_range("WebSocket port (0: any free one, logged)", 0, 65535))
        d("image_period_s", 0.2, float_range("at most one camera JPEG this often (s)", 0.0, 10.0))
        d("jpeg_quality", 80, int_range("JPEG quality of the camera stream", 10, 100))
        d("latched_period_s", 10.0, float_range(
            "a latched topic (goal and match images, keep-out, ...) is relayed again at most this "
            "often while clients stay; a new client gets the newest at once", 0.0, 3600.0))
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.image_period_s, self.quality = float(p("image_period_s")), int(p("jpeg_quality"))
        latched_period_s = float(p("latched_period_s"))
        self.channels: dict[str, foxglove.Channel] = {}
        self.latched: dict[int, bytes] = {}  # channel id -> newest message of a latched topic
        self.throttles: dict[int, LatchedThrottle] = {}  # channel id -> what to relay again
        self.sent = 0
        self.image_at = 0.0
        ns = self.get_namespace()
        self.relayed = {}  # topic -> its subscription
        for topic, (msgtype, latched) in topics.GRAPH_TOPICS.items():
            if topic in NOT_RELAYED:
                continue
            channel = self._channel(topics.resolved(topic, ns), msgtype)
            if latched:
                self.throttles[channel.id()] = LatchedThrottle(latched_period_s,
                                                               _starts_with_header(msgtype))
            self.relayed[topic] = self.create_subscription(
                message_class(msgtype), topic,
                lambda raw, c=channel, k=latched: self._relay(c, raw, k),
                _qos(topic, latched), raw=True)
        self.image_channel = self._channel(topics.resolved(COMPRESSED, ns),
                                           "sensor_msgs/msg/CompressedImage")
        subscribe_camera_stream(self, Image, topics.COLOR_IMAGE, self._on_colour)
        self.server = foxglove.start_server(name=f"ocmpc{ns if ns != '/' else ''}",
                                            host=str(p("host")), port=int(p("port")),
                                            server_listener=_Listener(self._on_subscribe))
        self.create_timer(1.0, self._relay_held)
        self.url = f"ws://{p('host')}:{self.server.port}"
        # which relayed topics no publisher has matched yet (DDS matching): what a client cannot
        # see arrive, e.g. a planner not started or not yet discovered
        NodeDiagnostics(self, lambda: (DiagnosticStatus.OK, f"serving on {self.url}", {
            "channels": len(self.channels), "sent": self.sent,
            "unmatched": " ".join(sorted(t for t, sub in self.relayed.items()
                                         if sub.get_publisher_count() == 0))}))
        self.get_logger().info(f"live view on {self.url}: {len(self.channels)} channels "
                               "(open it in Foxglove: Open connection -> Foxglove WebSocket)")

    def _channel(self, name: str, msgtype: str) -> foxglove.Channel:
        schema = foxglove.Schema(name=msgtype, encoding="ros2msg",
                                 data=message_definition(msgtype).encode())
        channel = foxglove.Channel(name, schema=schema, message_encoding="cdr")
        self.channels[name] = channel
        return channel

    def _relay(self, channel: foxglove.Channel, raw: bytes, latched: bool) -> None:
        if latched:
            self.latched[channel.id()] = raw
            if self.throttles[channel.id()].offer(raw, time.monotonic()) is None:
                return
        channel.log(raw, log_time=time.time_ns())
        self.sent += 1

    def _relay_held(self) -> None:
        now = time.monotonic()
        for name, channel in self.channels.items():
            throttle = self.throttles.get(channel.id())
            if throttle is not None and (raw := throttle.due(now)) is not None:
                channel.log(raw, log_time=time.time_ns())
                self.sent += 1

    def _on_colour(self, msg: Image) -> None:
        now = time.monotonic()
        if now - self.image_at < self.image_period_s or not self.image_channel.has_sinks():
            return
        self.image_at = now
        try:
            rgb = image_codec.decode_rgb(msg)
        except ImageDecodeError as exc:
            self.get_logger().warning(f"camera frame not shown: {exc}", throttle_duration_sec=5.0)
            return
        ok, jpeg = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if ok:
            out = CompressedImage(header=msg.header, format="jpeg", data=jpeg.tobytes())
            self.image_channel.log(serialize_message(out), log_time=time.time_ns())
            self.sent += 1

    def _on_subscribe(self, channel) -> None:
        """A client subscribed (the server's thread): the newest message of a latched topic."""
        if (raw := self.latched.get(channel.id)) is not None:
            self.channels[channel.topic].log(raw, log_time=time.time_ns())

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(LiveViewNode, "live_view", args)


if __name__ == "__main__":
    raise SystemExit(main())
