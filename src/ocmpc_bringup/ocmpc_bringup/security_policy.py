"""Who may publish, subscribe, serve and call what in the graph: its SROS2 access policy, made
from the topic table every node reads its names from (`ocmpc_core.topics`). No rclpy here.

The executor's one-planner guard stops mistakes (a second planner, a stray script), not
attackers: anyone in the ROS domain can publish a push. Against attackers, run the graph with
SROS2 (DDS security: each node's enclave holds a certificate and signed permissions) and this
policy, in which only the planners publish pushes and only the executor moves the arm:

    ros2 run ocmpc_bringup security_policy --out policy.xml   # = config/sros2_policy.xml
    ros2 security create_keystore keystore
    ros2 security create_permission keystore /ocmpc/planner policy.xml   # ... each enclave

Every node of the launch files and ProcessGraph runs with `--enclave /ocmpc/<node>` (ignored
while ROS_SECURITY_ENABLE is unset). tests/test_security_policy_graph.py checks that the policy
is exactly what the running nodes publish, subscribe, serve and call.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

from ocmpc_core import topics

ENCLAVE_ROOT = "/ocmpc"


@dataclass(frozen=True)
class Grants:
    """What one node may do. Names as the nodes use them: relative graph names (resolved in the
    node's namespace), absolute ones, or `~/` for the node's own (its lifecycle services)."""

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    reply: tuple[str, ...] = ()  # services it serves
    request: tuple[str, ...] = ()  # services it calls
    execute: tuple[str, ...] = ()  # actions it serves
    call: tuple[str, ...] = ()  # actions it calls
    lifecycle: bool = False  # a managed node: the lifecycle services and transition events


t = topics
CAMERA = (t.COLOR_IMAGE, t.COLOR_INFO, t.DEPTH_IMAGE, t.DEPTH_INFO)
# every rclpy node: logging, parameter events, the parameter and type-description services
NODE_PUBLISH = ("/rosout", "/parameter_events")
NODE_REPLY = tuple(f"~/{s}" for s in (
    "describe_parameters", "get_parameter_types", "get_parameters", "get_type_description",
    "list_parameters", "set_parameters", "set_parameters_atomically"))
LIFECYCLE_REPLY = tuple(f"~/{s}" for s in (
    "change_state", "get_available_states", "get_available_transitions", "get_state",
    "get_transition_graph"))
LIFECYCLE_PUBLISH = ("~/transition_event",)

# The graph's nodes (demo_graph, cell_graph, recording_graph) and what each uses. sim_bridge
# stands in for the Kinect, the arm's controller and (robot:=finger) the executor.
NODE_GRANTS: dict[str, Grants] = {
    "sim_bridge": Grants(
        publish=(*CAMERA, t.TF_STATIC, t.DIAGNOSTICS, t.JOINT_STATES, t.PUSH_STATUS,
                 t.SIM_ARM_STATUS, t.SIM_OBJECT_POSES),
        subscribe=(t.JOINT_TRAJECTORY, t.KEEP_OUT, t.PUSH),
        reply=(t.SIM_RESET,), execute=(t.FOLLOW_JOINT_TRAJECTORY,)),
    "goal_publisher": Grants(publish=(t.GOAL_IMAGE, t.DIAGNOSTICS, t.SIM_GOAL_POSES)),
    "goal_image": Grants(publish=(t.GOAL_IMAGE, t.DIAGNOSTICS),
                         subscribe=(t.COLOR_INFO, t.TF_STATIC), reply=(t.GOAL_IMAGE_REPUBLISH,)),
    "segmentation": Grants(
        publish=(t.DETECTED_OBJECTS, t.GOAL_OBJECTS, t.VIEW_IMAGE, t.VIEW_INFO, t.GOAL_VIEW_IMAGE,
                 t.GOAL_MATCH_IMAGE, t.PERCEPTION_STATUS, t.DIAGNOSTICS),
        subscribe=(t.COLOR_IMAGE, t.COLOR_INFO, t.DEPTH_IMAGE, t.GOAL_IMAGE, t.TF_STATIC),
        reply=(t.PERCEPTION_RESET,)),
    "tracker": Grants(
        publish=(t.TRACKED_OBJECTS, t.PERCEPTION_STATUS, t.DIAGNOSTICS),
        subscribe=(t.DETECTED_OBJECTS, t.PREDICTED_OBJECTS, t.PUSH_STATUS, t.VIEW_IMAGE,
                   t.VIEW_INFO, t.TF_STATIC),
        reply=(t.TRACKER_RESET,)),
    "planner": Grants(
        publish=(t.PUSH, t.KEEP_OUT, t.PREDICTED_OBJECTS, t.PLAN_MARKERS, t.PLANNER_STATUS,
                 t.DIAGNOSTICS),
        subscribe=(t.GOAL_OBJECTS, t.GOAL_VIEW_IMAGE, t.DETECTED_OBJECTS, t.TRACKED_OBJECTS,
                   t.PUSH_STATUS, t.VIEW_IMAGE, t.VIEW_INFO, t.TF_STATIC),
        request=(t.TRACKER_RESET,)),
    "push_executor": Grants(
        publish=(t.JOINT_TRAJECTORY, t.PUSH_STATUS, t.DIAGNOSTICS),
        subscribe=(t.PUSH, t.KEEP_OUT, t.JOINT_STATES, t.COLOR_IMAGE, t.DEPTH_IMAGE,
                   t.DEPTH_INFO, t.TF_STATIC),
        call=(t.FOLLOW_JOINT_TRAJECTORY,), lifecycle=True),
    "random_pusher": Grants(
        publish=(t.PUSH, t.RANDOM_PUSHER_STATUS, t.DIAGNOSTICS),
        subscribe=(t.PUSH_STATUS, t.RECORDER_STATUS, t.DEPTH_IMAGE, t.DEPTH_INFO, t.TF_STATIC),
        request=(t.SIM_RESET,)),  # its reset_service: the simulated table's
    "push_recorder": Grants(
        publish=(t.RECORDER_STATUS, t.DIAGNOSTICS),
        subscribe=(t.PUSH, t.PUSH_STATUS, t.RANDOM_PUSHER_STATUS, t.DETECTED_OBJECTS,
                   t.VIEW_IMAGE, t.VIEW_INFO, t.COLOR_INFO, t.DEPTH_IMAGE, t.TF_STATIC)),
    "live_view": Grants(  # relays the graph's topics, all but the depth frames
        publish=(t.DIAGNOSTICS,),
        subscribe=tuple(n for n in t.GRAPH_TOPICS if n != t.DEPTH_IMAGE)),
}


def _episode_recorder() -> Grants:
    """The episode recorder subscribes to every topic the graph's nodes publish (its own and the
    ones it discovers), the controller's action topics included, but the graph's plumbing."""
    published = {n for g in NODE_GRANTS.values() for n in g.publish} - set(NODE_PUBLISH)
    actions = {f"{a}/_action/{k}" for g in NODE_GRANTS.values() for a in g.execute
               for k in ("feedback", "status")}
    lifecycle = {f"{n}/transition_event" for n, g in NODE_GRANTS.items() if g.lifecycle}
    return Grants(publish=(t.DIAGNOSTICS,),
                  subscribe=tuple(sorted(published | set(t.GRAPH_TOPICS) | actions | lifecycle)))


NODE_GRANTS["episode_recorder"] = _episode_recorder()


def resolve(name: str, node: str, namespace: str = "/") -> str:
    """The full name of `name` as `node` in `namespace` uses it: absolute names as they are,
    `~/x` under the node's name, the rest under the namespace."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    if name.startswith("~/"):
        return f"{ns}/{node}/{name[2:]}"
    return name if name.startswith("/") else f"{ns}/{name}"


def endpoints(node: str, namespace: str = "/") -> dict[str, set[str]]:
    """What `node` may do, by kind (publish, subscribe, reply, request, execute, call), every
    name resolved: what the ROS graph shows of the node when it runs in `namespace`."""
    g = NODE_GRANTS[node]
    kinds = {
        "publish": (*NODE_PUBLISH, *g.publish, *(LIFECYCLE_PUBLISH if g.lifecycle else ())),
        "subscribe": g.subscribe,
        "reply": (*NODE_REPLY, *g.reply, *(LIFECYCLE_REPLY if g.lifecycle else ())),
        "request": g.request, "execute": g.execute, "call": g.call,
    }
    return {k: {resolve(n, node, namespace) for n in names} for k, names in kinds.items()}


def enclave(node: str) -> str:
    """The enclave (keystore path) a node of the graph runs in."""
    return f"{ENCLAVE_ROOT}/{node}"


_ELEMENTS = (("topics", "topic", ("publish", "subscribe")),
             ("services", "service", ("reply", "request")),
             ("actions", "action", ("execute", "call")))


def policy_xml(namespace: str = "/") -> str:
    """The SROS2 policy (format 0.2.0, as `ros2 security create_permission` reads it): one
    enclave per node, each allowed exactly its endpoints; everything else is denied."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             "<!-- generated by `ros2 run ocmpc_bringup security_policy`"
             + ("" if ns == "/" else f" for the namespace {ns}") + ": do not edit -->",
             '<policy version="0.2.0">', "  <enclaves>"]
    for node in sorted(NODE_GRANTS):
        allowed = endpoints(node, ns)
        lines += [f'    <enclave path="{enclave(node)}">', "      <profiles>",
                  f'        <profile ns="{ns}" node="{node}">']
        for group, item, kinds in _ELEMENTS:
            for kind in kinds:
                if allowed[kind]:
                    lines.append(f'          <{group} {kind}="ALLOW">')
                    lines += [f"            <{item}>{escape(n)}</{item}>"
                              for n in sorted(allowed[kind])]
                    lines.append(f"          </{group}>")
        lines += ["        </profile>", "      </profiles>", "    </enclave>"]
    return "\n".join(lines + ["  </enclaves>", "</policy>", ""])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="security_policy", description=(
        "Write the graph's SROS2 access policy: each node may publish, subscribe, serve and "
        "call only what it uses; only the planners publish pushes, only push_executor commands "
        "the arm's controller."))
    ap.add_argument("--namespace", default="/", help="the cell's namespace (default: root)")
    ap.add_argument("--out", default="-", help="the policy file (default: standard output)")
    args = ap.parse_args(argv)
    text = policy_xml(args.namespace)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text)
        print(f"security_policy: {len(NODE_GRANTS)} enclaves under {ENCLAVE_ROOT} -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
