"""A test-side rclpy node that records the latest message on each topic it is asked to watch."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

# The bridge's fast mode (the models' own 128 px camera, no sensor noise) for tests whose subject
# is not the camera; the graph's default is the Kinect V2 qhd camera with noise.
FAST_CAMERA = ["-p", "camera:=model", "-p", "noise:=none"]


def isolated_test_env() -> dict[str, str]:
    """A fresh isolated ROS environment, also applied to this test process (for its Probe)."""
    import os

    from ocmpc_bringup.process_graph import isolated_ros_env

    env = isolated_ros_env()  # the Fast DDS profile is this process's already (conftest)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    return env


@dataclass(frozen=True)
class Publications:
    """What a publisher did, told apart from what this probe missed: header stamps and the
    publisher's sequence numbers of the messages received, in order."""

    stamps: np.ndarray
    sequence: np.ndarray

    @property
    def published(self) -> int:
        return int(self.sequence[-1] - self.sequence[0] + 1) if len(self.sequence) else 0

    @property
    def missed(self) -> int:
        """Published in the span but never received (the probe's loss, not the publisher's)."""
        return self.published - len(self.sequence)

    def rate_hz(self) -> float:
        """The publisher's rate over the span, from its own stamps and sequence numbers."""
        return (self.published - 1) / float(self.stamps[-1] - self.stamps[0])

    def longest_gap_s(self) -> float:
        """The longest time between two messages published one after the other (pairs with a
        missed message between them say nothing of the publisher and are left out)."""
        next_one = np.diff(self.sequence) == 1
        return float(np.diff(self.stamps)[next_one].max(initial=0.0))

    def gaps_over(self, seconds: float) -> np.ndarray:
        next_one = np.diff(self.sequence) == 1
        gaps = np.diff(self.stamps)[next_one]
        return np.sort(gaps[gaps > seconds])


class Probe:
    """Owns an rclpy context on the given domain; `spin_until` drives it until a condition
    holds.
    """

    def __init__(self, domain_id: int, name: str = "test_probe") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.latest: dict[str, object] = {}
        self.history: dict[str, list] = {}
        self.subscriptions: dict[str, object] = {}
        self.sequence: dict[str, list[int]] = {}  # watch_stream: publication sequence numbers

    def watch_stream(self, msg_type, topic: str, depth: int = 2000) -> None:
        """Watch a stream (e.g. 100 Hz joint states) with a deep history, keeping each message's
        publication sequence number (`publications(topic)`). DDS queues what arrives while this
        process is held up (a loaded machine, a garbage collection in a big test worker); with
        the graph's depth-2 profile a 0.5 s hold-up of the probe dropped ~50 joint states and read
        as a 0.5 s gap in the publisher's stamps."""
        stream = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                            history=HistoryPolicy.KEEP_LAST)

        def store(msg, info, topic=topic):
            self.latest[topic] = msg
            self.history.setdefault(topic, []).append(msg)
            self.sequence.setdefault(topic, []).append(int(info["publication_sequence_number"]))

        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, store, stream)

    def publications(self, topic: str, start: int = 0) -> Publications:
        """The stamps and publication sequence numbers of the stream's messages from index
        `start` of its history."""
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                  for m in self.history.get(topic, [])[start:]]
        return Publications(np.array(stamps), np.array(self.sequence.get(topic, [])[start:]))

    def watch(self, msg_type, topic: str, qos) -> None:
        def store(msg, topic=topic):
            self.latest[topic] = msg
            self.history.setdefault(topic, []).append(msg)

        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, store, qos)

    def matched(self, topic: str) -> int:
        """Publishers matched with this probe's subscription to `topic` (DDS matching: a
        one-shot message published after this is received)."""
        return self.subscriptions[topic].get_publisher_count()

    def watch_all(self, subscriptions: list[tuple]) -> None:
        """watch() each (msg_type, topic, qos)."""
        for msg_type, topic, qos in subscriptions:
            self.watch(msg_type, topic, qos)

    def spin_until(self, predicate, timeout_s: float, what: str = "condition"):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            self.executor.spin_once(timeout_sec=0.05)
        raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")

    def spin(self, seconds: float) -> None:
        """Keep receiving for `seconds`."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def call(self, srv_type, name: str, request, timeout_s: float = 15.0,
             resend_s: float | None = None):
        """Call a service over DDS and return its response. `resend_s` (for idempotent services
        only, e.g. parameters): send the request again after that long without a reply — a
        reply sent before the server's writer has matched this new client's reader is lost
        (seen once in a fresh-clone run: a parameter set never answered in 60 s)."""
        client = self.node.create_client(srv_type, name)
        self.spin_until(client.service_is_ready, timeout_s, f"service {name}")
        deadline = time.monotonic() + timeout_s
        futures = [client.call_async(request)]
        while not any(f.done() for f in futures):
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for the reply of "
                                     f"{name}")
            self.executor.spin_once(timeout_sec=0.05)
            if resend_s is not None and time.monotonic() > deadline - timeout_s + resend_s * len(
                    futures):
                futures.append(client.call_async(request))
        self.node.destroy_client(client)
        return next(f for f in futures if f.done()).result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
