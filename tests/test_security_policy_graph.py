"""The SROS2 policy is exactly what the running nodes use: every node of the demo graph (arm,
live view, episode recorder) and of the recording graph, and in a second namespace the bridge
with the floating finger and `goal_image publish`, is started; what the ROS graph shows each one
publishing, subscribing, serving and calling (topics, services, actions) must equal its enclave's
grants in `security_policy` — a publisher or client added to a node without its grant, or a
grant no node uses any more, fails here. The episode recorder subscribes to what it discovers,
so it must only stay within its grants."""

import time

import numpy as np
import pytest
from rclpy.action import graph as action_graph

from ocmpc_bringup import security_policy as sp
from ocmpc_bringup.demo_graph import NodeSpec, demo_graph, recording_graph
from ocmpc_bringup.goal_file import GoalImage, save_goal
from ocmpc_bringup.process_graph import ProcessGraph

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph

FAST = {"camera": "model", "noise": "none"}
DISCOVERING = {"episode_recorder"}  # subscribes to topics as they appear: within its grants


def _observed(node, name: str, ns: str) -> dict[str, set[str]]:
    """What the ROS graph shows of node `name` in `ns`, by the policy's kinds; an action's
    topics and services count as the action."""
    def names(pairs):
        return {n for n, _ in pairs}

    topics_out = names(node.get_publisher_names_and_types_by_node(name, ns))
    topics_in = names(node.get_subscriber_names_and_types_by_node(name, ns))
    served = names(node.get_service_names_and_types_by_node(name, ns))
    called = names(node.get_client_names_and_types_by_node(name, ns))
    executes = names(action_graph.get_action_server_names_and_types_by_node(node, name, ns))
    calls = names(action_graph.get_action_client_names_and_types_by_node(node, name, ns))

    def plain(found: set[str], actions: set[str]) -> set[str]:
        return {n for n in found if not any(n.startswith(a + "/_action/") for a in actions)}

    return {"publish": plain(topics_out, executes), "subscribe": plain(topics_in, calls),
            "reply": plain(served, executes), "request": plain(called, calls),
            "execute": executes, "call": calls}


def _in_root(names: set[str], ns: str) -> set[str]:
    """`names` as they read in the root namespace (/b/ocmpc/push -> /ocmpc/push)."""
    prefix = ns.rstrip("/")
    return {n[len(prefix):] if prefix and n.startswith(prefix + "/") else n for n in names}


def _differences(graphs: list[tuple[object, list[tuple[str, str]]]]) -> list[str]:
    """Each running node's endpoints beyond its grants, and the grants none of the instances
    of that node uses (the finger bridge subscribes to pushes, the arm's serves the controller).
    `graphs`: (a probe's node, the (name, namespace) of each node in its domain)."""
    seen: dict[str, dict[str, set[str]]] = {}
    for node, instances in graphs:
        running = set(node.get_node_names_and_namespaces())
        if absent := [f"{ns.rstrip('/')}/{n}" for n, ns in instances if (n, ns) not in running]:
            return [f"not in the graph yet: {absent}"]
        for name, ns in instances:
            for kind, names in _observed(node, name, ns).items():
                seen.setdefault(name, {}).setdefault(kind, set()).update(_in_root(names, ns))
    out = []
    for name, kinds in seen.items():
        for kind, allowed in sp.endpoints(name).items():
            extra, unused = kinds[kind] - allowed, allowed - kinds[kind]
            if extra:
                out.append(f"{name} {kind}: {sorted(extra)} without a grant")
            if unused and name not in DISCOVERING:
                out.append(f"{name} {kind}: {sorted(unused)} granted, not used")
    return out


def test_each_running_node_uses_exactly_what_its_enclave_grants(tmp_path):
    """Two graphs, each in a ROS domain of its own (a recorder records every topic it finds,
    another cell's too)."""
    goal = save_goal(GoalImage(np.zeros((128, 128, 3), np.uint8), tmp_path / "goal.png"))[0]
    specs = demo_graph(camera=FAST, planner={"compile": False}, record=str(tmp_path / "bag"),
                       live_view={"port": 0})
    specs += [s for s in recording_graph(str(tmp_path / "rec"), camera=FAST)
              if s.name in ("push_recorder", "random_pusher")]
    second = [NodeSpec("sim_bridge", "ocmpc_sim_bridge", "sim_bridge",
                       {**FAST, "robot": "finger"}, namespace="/b"),
              NodeSpec("goal_image", "ocmpc_bringup", "goal_image", namespace="/b",
                       arguments=("publish", str(goal)))]
    first = [(s.name, "/") for s in specs]
    other = [(s.name, "/b") for s in second]
    assert {n for n, _ in first + other} == set(sp.NODE_GRANTS), "every enclave's node runs"

    with ProcessGraph(tmp_path / "logs", isolated_test_env()) as g, \
            ProcessGraph(tmp_path / "logs_b", isolated_test_env()) as h:
        g.start_all(specs)
        h.start_all(second)
        probes = [Probe(g.domain_id, "policy_check"), Probe(h.domain_id, "policy_check")]
        try:
            # the nodes start in turn on a loaded machine: wait until the graph shows them all
            # as granted (or 150 s), then say what differs
            deadline, found = time.monotonic() + 150.0, ["not looked"]
            while time.monotonic() < deadline:
                for probe in probes:
                    probe.spin(0.5)
                found = _differences([(probes[0].node, first), (probes[1].node, other)])
                if not found:
                    break
            died = {n: p.returncode for x in (g, h) for n, p in x.procs.items()
                    if p.poll() is not None}
            assert not found, "\n".join(found + [f"exited: {died}"])
        finally:
            for probe in probes:
                probe.close()
