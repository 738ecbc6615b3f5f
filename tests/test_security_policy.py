"""The graph's SROS2 policy (ocmpc_bringup.security_policy): the shipped file is what the code
generates; only the planners publish pushes and only push_executor commands the arm; every node
the launch files start has its enclave; names resolve in a cell's namespace. That it is exactly
what the running nodes use: test_security_policy_graph.py."""

import xml.etree.ElementTree as ET
from pathlib import Path

from ocmpc_bringup import security_policy as sp
from ocmpc_bringup.demo_graph import cell_graph, demo_graph, recording_graph
from ocmpc_core import topics

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "src/ocmpc_bringup/config/sros2_policy.xml"


def _allowed(root: ET.Element, group: str, kind: str, name: str) -> set[str]:
    """The nodes whose profile allows `kind` (publish, call, ...) on `name`."""
    return {p.get("node") for p in root.iter("profile")
            for g in p.findall(group) if g.get(kind) == "ALLOW"
            and name in [e.text for e in g]}


def test_the_shipped_policy_is_what_the_code_generates():
    assert SHIPPED.read_text() == sp.policy_xml(), (
        "config/sros2_policy.xml is stale: ros2 run ocmpc_bringup security_policy "
        "--out src/ocmpc_bringup/config/sros2_policy.xml")


def test_only_the_planners_push_and_only_the_executor_commands_the_arm():
    root = ET.fromstring(sp.policy_xml())
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    assert _allowed(root, "topics", "publish", "/ocmpc/push") == {"planner", "random_pusher"}
    assert _allowed(root, "topics", "publish", "/joint_trajectory_controller/joint_trajectory") \
        == {"push_executor"}
    fjt = "/joint_trajectory_controller/follow_joint_trajectory"
    assert _allowed(root, "actions", "call", fjt) == {"push_executor"}
    assert _allowed(root, "actions", "execute", fjt) == {"sim_bridge"}  # the real cell's driver
    # everything is listed, nothing is a wildcard; only ALLOW rules (the rest is denied)
    names = [e.text for e in root.iter() if e.tag in ("topic", "service", "action")]
    assert names and not any("*" in n for n in names)
    assert {v for e in root.iter() for k, v in e.attrib.items()
            if k in ("publish", "subscribe", "reply", "request", "execute", "call")} == {"ALLOW"}


def test_every_node_the_launch_files_start_has_an_enclave():
    specs = (demo_graph(record="/bag", live_view={}, goal_image="/g.png")
             + demo_graph(goal_image="") + cell_graph() + recording_graph("/rec"))
    root = ET.fromstring(sp.policy_xml())
    enclaves = {e.get("path"): e.find("profiles/profile").get("node")
                for e in root.iter("enclave")}
    assert {s.enclave: s.name for s in specs}.items() <= enclaves.items()


def test_names_resolve_in_the_cells_namespace():
    allowed = sp.endpoints("push_executor", "/cell_a")
    assert "/cell_a/ocmpc/push" in allowed["subscribe"]
    assert "/diagnostics" in allowed["publish"]  # absolute: one per system
    assert {"/cell_a/push_executor/change_state", "/cell_a/push_executor/get_state"} \
        <= allowed["reply"]
    assert allowed["call"] == {"/cell_a/" + topics.FOLLOW_JOINT_TRAJECTORY}
    root = ET.fromstring(sp.policy_xml("/cell_a"))
    assert {p.get("ns") for p in root.iter("profile")} == {"/cell_a"}


def test_the_command_writes_the_policy(tmp_path, capsys):
    assert sp.main(["--namespace", "/cell_b", "--out", str(tmp_path / "p.xml")]) == 0
    assert (tmp_path / "p.xml").read_text() == sp.policy_xml("/cell_b")
    assert "enclaves under /ocmpc" in capsys.readouterr().out
