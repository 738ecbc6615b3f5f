"""A test-side rclpy node that records the latest message on each topic it is asked to watch."""

from __future__ import annotations

import time

import rclpy
from rclpy.node import Node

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
