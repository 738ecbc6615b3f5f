"""`ros2 run ocmpc_recording episode_recorder`: every topic of the graph into a rosbag2 MCAP bag,
as `ros2 bag record -a -s mcap` would (the real cell can use that instead; this node exists
because this machine has no ros2cli).

The graph's own topics (`topics.GRAPH_TOPICS`) are subscribed from the start, so nothing
published right after a node starts is lost to discovery; any other topic is discovered every
`discovery_period_s`, but another cell's (a topic under the namespace of other running nodes:
a graph in `/cell_a` records neither `/cell_b`'s topics nor, in the root namespace, the cells').
With `topics` set, only those are recorded. Each is subscribed raw
(serialized bytes, never decoded), reliable (best effort for best-effort publishers), transient
local where its publisher is latched, and written with its receive time. The bag is closed
(metadata.yaml written) when the node shuts down.

With `pushes_after` set (the demo sets the tracked estimates), the push topic is subscribed only
once a message on that topic has been recorded: a planner waits for this subscription
(`push_subscribers`), so its first push follows an estimate in the bag (a replay starts from the
scene before it). Subscribed with the rest, this recorder's push subscription could match before
its estimate subscription did: a demo bag under a loaded test suite began 21 ms after the first
push.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ocmpc_core import topics
from ocmpc_core.node_runtime import NodeDiagnostics, float_range, run_node

from .episode_bag import BagError, EpisodeBagWriter, message_class

SKIPPED = ("/parameter_events", "/rosout")  # graph plumbing, not the episode


class EpisodeRecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("episode_recorder")
        self.declare_parameter("out", "out/episode_bag")
        self.declare_parameter("topics", [""])
        self.declare_parameter("discovery_period_s", 0.5,
                               float_range("how often new topics are looked for (s)", 0.05, 60))
        self.declare_parameter("pushes_after", "")
        out = str(self.get_parameter("out").value)
        # full names (the graph's are relative: this node's namespace is the graph's)
        self.only = {self.resolve_topic_name(t) for t in self.get_parameter("topics").value if t}
        after = str(self.get_parameter("pushes_after").value)
        self.pushes_after = self.resolve_topic_name(after) if after else None
        self.push_topic = self.resolve_topic_name(topics.PUSH)
        if self.pushes_after and self.only and self.pushes_after not in self.only:
            raise ValueError(f"pushes_after {self.pushes_after} is not among the recorded topics "
                             f"{sorted(self.only)}: the pushes would never be recorded")
        self.bag = EpisodeBagWriter(out)  # BagError (a ValueError) if it exists: exit 2
        self.subs: dict[str, object] = {}
        for name, (msgtype, latched) in topics.GRAPH_TOPICS.items():
            topic = self.resolve_topic_name(name)
            if (not self.only or topic in self.only) and not self._push_deferred(topic):
                self._subscribe(topic, msgtype, latched, best_effort=False)
        self.create_timer(float(self.get_parameter("discovery_period_s").value), self._discover)
        NodeDiagnostics(self)
        self._discover()
        self.get_logger().info(f"recording {'all topics' if not self.only else sorted(self.only)}"
                               f" into {out}")

    def _discover(self) -> None:
        # another cell's topics (under a namespace of other running nodes) are not this graph's
        mine = self.get_namespace().rstrip("/")
        others = {ns.rstrip("/") + "/" for _, ns in self.get_node_names_and_namespaces()
                  if ns.rstrip("/") not in ("", mine)}
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in SKIPPED or (self.only and topic not in self.only) \
                    or self._push_deferred(topic) \
                    or any(topic.startswith(o) and not topic.startswith(mine + "/")
                           for o in others):
                continue
            msgtype = types[0]
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue  # only subscribers so far: nothing to record yet
            latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for p in pubs)
            # a reliable subscription never matches a best-effort publisher
            best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                              for p in pubs)
            self._subscribe(topic, msgtype, latched, best_effort)

    def _subscribe(self, topic: str, msgtype: str, latched: bool, best_effort: bool) -> None:
        try:
            cls = message_class(msgtype)
            self.bag.add_topic(topic, msgtype, latched)
        except (ImportError, AttributeError, ValueError, BagError) as exc:
            self.get_logger().error(f"{topic} ({msgtype}) not recorded: {exc}")
            self.subs[topic] = None
            return
        qos = QoSProfile(
            depth=1 if latched else 100, history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
            else DurabilityPolicy.VOLATILE)
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda raw, t=topic: self._write(t, raw), qos, raw=True)

    def _push_deferred(self, topic: str) -> bool:
        """Whether `topic` is the push topic and waits for a message on `pushes_after`."""
        return topic == self.push_topic and self.pushes_after is not None \
            and self.bag.counts.get(self.pushes_after, 0) == 0

    def _write(self, topic: str, raw: bytes) -> None:
        self.bag.write(topic, self.get_clock().now().nanoseconds, raw)
        if topic == self.pushes_after and self.push_topic not in self.subs \
                and (not self.only or self.push_topic in self.only):
            self.get_logger().info(f"{topic} recorded: subscribing to {self.push_topic}")
            msgtype, latched = topics.GRAPH_TOPICS[topics.PUSH]
            self._subscribe(self.push_topic, msgtype, latched, best_effort=False)

    def destroy_node(self) -> None:
        self.bag.close()
        counts = ", ".join(f"{t} {n}" for t, n in sorted(self.bag.counts.items()))
        self.get_logger().info(f"bag {self.bag.path} closed: {counts}")
        super().destroy_node()


def main(args=None) -> int:
    return run_node(EpisodeRecorderNode, "episode_recorder", args)


if __name__ == "__main__":
    raise SystemExit(main())
