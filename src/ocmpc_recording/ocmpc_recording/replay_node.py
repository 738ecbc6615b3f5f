"""`ros2 run ocmpc_recording replay BAG`: re-publish a recorded episode into the graph, with its
original timing (scaled by --rate), as `ros2 bag play` would.

Messages go out as recorded (serialized bytes, their header stamps untouched), latched topics
latched. `--exclude` leaves out the topics of the nodes being re-run: replaying camera, pushes and
predictions into fresh segmentation + tracker nodes, say, with their own outputs excluded,
reproduces what they computed live.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ocmpc_core.topics import resolved

from .episode_bag import BagError, bag_messages, bag_topics, message_class


def replay(bag: str, exclude: set[str], rate: float, wait_s: float,
           await_topics: tuple[str, ...] = (), await_s: float = 60.0) -> dict[str, int]:
    """`await_topics`: before the first message, wait (up to `await_s`) until each of these
    topics' publishers has matched a subscription, instead of sleeping `wait_s` and hoping
    discovery was done (a loaded machine can take longer)."""
    exclude = {resolved(n) for n in exclude}  # a bag has full names
    topics = [t for t in bag_topics(bag) if t.topic not in exclude]
    rclpy.init()
    node = rclpy.create_node("replay")
    try:
        pubs = {}
        for t in topics:
            qos = QoSProfile(
                depth=1 if t.latched else 10, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if t.latched
                else DurabilityPolicy.VOLATILE)
            pubs[t.topic] = node.create_publisher(message_class(t.msgtype), t.topic, qos)
        waited = [resolved(t) for t in await_topics]
        if missing := [t for t in waited if t not in pubs]:
            raise BagError(f"--await names topics the replay does not publish: {missing}")
        deadline = time.monotonic() + await_s
        while unmatched := [t for t in waited if pubs[t].get_subscription_count() == 0]:
            if time.monotonic() > deadline:
                raise BagError(f"no subscriber matched within {await_s:.0f} s: {unmatched}")
            time.sleep(0.05)
        if not waited:
            time.sleep(wait_s)  # discovery: let the subscribers match before the first message
        sent = {t: 0 for t in pubs}
        start = t0 = None
        for msg in bag_messages(bag, set(pubs)):
            if t0 is None:
                t0, start = msg.stamp_ns, time.monotonic()
            delay = start + (msg.stamp_ns - t0) * 1e-9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[msg.topic].publish(msg.raw)
            sent[msg.topic] += 1
        time.sleep(wait_s)  # the last messages' subscribers are still working on them
        return sent
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", help="rosbag2 folder (metadata.yaml + .mcap)")
    ap.add_argument("--exclude", nargs="*", default=[], help="topics not to publish")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed (default 1.0)")
    ap.add_argument("--wait", type=float, default=2.0, help="discovery wait before/after (s)")
    ap.add_argument("--await", dest="await_topics", nargs="*", default=[], metavar="TOPIC",
                    help="start once these topics' subscribers have matched (instead of the "
                         "wait before), failing after --await-timeout")
    ap.add_argument("--await-timeout", type=float, default=60.0)
    a = ap.parse_args(rclpy.utilities.remove_ros_args(argv if argv is not None else sys.argv)[1:]
                      if argv is None else argv)
    if a.rate <= 0:
        print("replay: --rate must be positive", file=sys.stderr)
        return 2
    try:
        sent = replay(a.bag, set(a.exclude), a.rate, a.wait, tuple(a.await_topics),
                      a.await_timeout)
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(f"replay: {sum(sent.values())} messages on {len(sent)} topics from {a.bag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
