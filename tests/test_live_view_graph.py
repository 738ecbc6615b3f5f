"""The live view during a demo episode, as Foxglove sees it: a WebSocket client (the Foxglove
WebSocket protocol) connects to live_view, subscribes, and receives camera JPEGs, the planner's
markers and every node's diagnostics as ROS 2 CDR messages it can decode. Real processes."""

import asyncio
import json
import socket
import struct
import time

import cv2
import numpy as np
import pytest
import websockets
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph

from ros_probe import isolated_test_env

pytestmark = pytest.mark.graph
WANTED = {"/camera/color/image_raw/compressed": CompressedImage,
          "/ocmpc/plan/markers": MarkerArray, "/diagnostics": DiagnosticArray,
          "/tf_static": TFMessage}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


NODES = {"segmentation", "tracker", "planner", "sim_bridge", "live_view"}


def _diagnosed(arrays: list) -> set[str]:
    """The nodes that reported in these /diagnostics arrays."""
    return {s.name for array in arrays for s in array.status}


def _enough(got: dict, enough: int) -> bool:
    """Every wanted topic has `enough` messages (the latched /tf_static: one), and /diagnostics
    has a report from every node (planner and tracker import torch and report seconds after the
    others: a count of arrays alone raced them)."""
    return all(len(v) >= (1 if t == "/tf_static" else enough) for t, v in got.items()) and \
        NODES <= _diagnosed(got["/diagnostics"])


def _markers_matched(got: dict) -> bool:
    """Whether a live_view status on /diagnostics has the plan markers matched."""
    for array in got["/diagnostics"]:
        for status in array.status:
            if status.name.endswith("live_view"):
                values = {kv.key: kv.value for kv in status.values}
                if "unmatched" in values and "plan/markers" not in values["unmatched"]:
                    return True
    return False


async def _watch(port: int, timeout_s: float, enough: int, subscribed) -> tuple[dict, dict]:
    """(advertised channels by topic, decoded messages by topic) once `_enough` holds or the time
    is up; `subscribed()` is called once every wanted channel is subscribed."""
    deadline = time.monotonic() + timeout_s
    while True:  # the server starts a few seconds after the process
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}",
                                          subprotocols=["foxglove.sdk.v1",
                                                        "foxglove.websocket.v1"])
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.5)
    channels, got, subscriptions = {}, {t: [] for t in WANTED}, {}
    called = False
    async with ws:
        while time.monotonic() < deadline and not _enough(got, enough):
            try:
                frame = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    new = [c for c in message["channels"] if c["topic"] in WANTED]
                    for c in new:
                        channels[c["topic"]] = c
                        subscriptions[len(subscriptions) + 1] = c["topic"]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": i, "channelId": channels[t]["id"]} for i, t in
                        subscriptions.items() if t in {c["topic"] for c in new}]}))
                continue
            assert frame[0] == 0x01  # message data: subscription id, log time, payload
            sub, = struct.unpack_from("<I", frame, 1)
            topic = subscriptions[sub]
            got[topic].append(deserialize_message(frame[13:], WANTED[topic]))
            # the goal once every channel is subscribed and the live view's own subscription to
            # the plan markers has matched the planner's publisher (its diagnostics say so): a
            # short episode could end before that on a loaded machine
            if not called and set(channels) == set(WANTED) and _markers_matched(got):
                called = True
                subscribed()
    return channels, got


async def _count(port: int, topic: str, seconds: float) -> int:
    """A second client: connects, subscribes to `topic` and counts its messages for `seconds`."""
    count, deadline = 0, time.monotonic() + seconds
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[
            "foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                for c in message.get("channels", []) if message["op"] == "advertise" else []:
                    if c["topic"] == topic:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 1, "channelId": c["id"]}]}))
            elif frame[0] == 0x01:
                deserialize_message(frame[13:], Image)
                count += 1
    return count


def test_a_foxglove_client_sees_camera_markers_and_diagnostics_during_an_episode(tmp_path):
    port = _free_port()
    specs = demo_graph(seed=3, n_objects=2, goal_distance_m=0.06, max_steps=6, robot="finger",
                       camera={"camera": "model", "noise": "none"},
                       planner={"compile": False}, live_view={"port": port})
    goal = next(s for s in specs if s.name == "goal_publisher")
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        # the goal (and so the episode) only once the client listens: plan markers are not
        # latched, and a short episode could end before a loaded machine has the client connected
        g.start_all([s for s in specs if s is not goal])
        channels, got = asyncio.run(_watch(port, 120, enough=2, subscribed=lambda: g.start_spec(
            goal)))
        # the first client has gone; a second one gets the latched goal image at once, and not
        # again every time the goal publisher republishes it (every second, new stamp, same image)
        goal_images = asyncio.run(_count(port, "/ocmpc/goal_image", 4.0))
        view_log = g.log("live_view")
        logs = "\n".join(f"--- {n}\n{g.log(n)[-1200:]}" for n in g.procs)
    assert all(got[t] for t in WANTED), ({t: len(v) for t, v in got.items()}, logs)
    assert goal_images == 1, (goal_images, view_log[-2000:])
    assert "Callback failed" not in view_log, view_log[-2000:]  # the disconnect, per channel
    for topic, cls in WANTED.items():  # ROS 2 CDR with the message definition as schema
        c = channels[topic]
        assert (c["encoding"], c["schemaEncoding"]) == ("cdr", "ros2msg"), c
        assert c["schemaName"] == cls.__module__.split(".")[0] + "/msg/" + cls.__name__
    jpeg = got["/camera/color/image_raw/compressed"][-1]
    image = cv2.imdecode(np.frombuffer(bytes(jpeg.data), np.uint8), cv2.IMREAD_COLOR)
    assert jpeg.format == "jpeg" and image.shape == (128, 128, 3)
    markers = [m for array in got["/ocmpc/plan/markers"] for m in array.markers]
    assert len(markers) > 10  # DELETEALL, samples, elites, the chosen push, goals
    nodes = _diagnosed(got["/diagnostics"])
    assert NODES <= nodes, (nodes, logs)
    frames = {t.child_frame_id for t in got["/tf_static"][0].transforms}
    assert "camera_color_optical_frame" in frames
