"""The shipped parameter files against the nodes, live over DDS: config/sim.yaml and cell.yaml
name every parameter each node of their graph declares and nothing else, and each node runs
with the file's values (or the graph's own override, which wins). A QoS override in a file
reaches the camera subscription."""

import subprocess
import time

import pytest
import yaml
from rclpy.qos import ReliabilityPolicy

from ocmpc_bringup.demo_graph import (
    CELL_PARAMS,
    SIM_PARAMS,
    cell_graph,
    demo_graph,
    shipped_params,
)
from ocmpc_bringup.params_dump_node import node_parameters
from ocmpc_bringup.params_file import load
from ocmpc_bringup.process_graph import ProcessGraph, resolve_executable
from ocmpc_core import topics

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph


def _running_parameters(g: ProcessGraph, probe: Probe, names: list[str]) -> dict[str, dict]:
    """node -> {parameter: value}, asked of each running node (its parameter services)."""
    out = {}
    for name in names:
        deadline = time.monotonic() + 90
        while True:
            try:
                out[name] = {p.name: p.value for p in node_parameters(probe.node, f"/{name}", 5)}
                break
            except TimeoutError:
                if time.monotonic() > deadline or g.procs[name].poll() is not None:
                    raise AssertionError(f"{name}'s parameters never answered\n{g.log(name)}")
    return out


def _check_file_against_graph(tmp_path, file_name: str, specs) -> None:
    path = shipped_params(file_name)
    sections = load(path)
    shared = sections.pop("**", {})
    names = [s.name for s in specs]
    with ProcessGraph(tmp_path / "logs", isolated_test_env()) as g:
        g.start_all(specs)
        probe = Probe(g.domain_id)
        try:
            running = _running_parameters(g, probe, names)
        finally:
            probe.close()
    problems = []
    for spec in specs:
        declared, section = running[spec.name], sections.get(spec.name, {})
        missing = set(declared) - set(section) - set(shared)
        stale = set(section) - set(declared)
        problems += [f"{spec.name}.{p}: declared, not in {file_name}" for p in sorted(missing)]
        problems += [f"{spec.name}.{p}: in {file_name}, not declared" for p in sorted(stale)]
        for p, value in declared.items():
            if p in spec.parameters:  # the graph's own value wins over the file
                expected = yaml.safe_load(str(spec.parameters[p]).lower() if isinstance(
                    spec.parameters[p], bool) else str(spec.parameters[p]))
            elif p in section or p in shared:
                expected = section[p] if p in section else shared[p]
            else:
                continue
            if value != expected and not (value == [] and expected == [""]):
                problems.append(f"{spec.name}.{p}: runs with {value!r}, expected {expected!r}")
    unused = set(shared) - {p for d in running.values() for p in d}
    problems += [f"/**.{p}: in {file_name}, declared by no node of the graph" for p in unused]
    assert not problems, "\n".join(problems)
    assert set(sections) <= set(names) | {"push_recorder", "random_pusher"}, sections.keys()


def test_sim_yaml_is_every_parameter_of_the_demo_graph_and_takes_effect(tmp_path):
    # the graph's own values differ from the file's: they must win (max_steps 40 in the file)
    specs = demo_graph(seed=5, max_steps=7, record=str(tmp_path / "bag"),
                       live_view={"port": 0})  # any free port (8765 in the file)
    assert all(s.params_file == shipped_params(SIM_PARAMS) for s in specs)
    _check_file_against_graph(tmp_path, SIM_PARAMS, specs)


def test_cell_yaml_is_every_parameter_of_the_cell_graph_and_takes_effect(tmp_path):
    specs = cell_graph(speed_ratio=0.2)  # 0.1 in the file
    assert all(s.params_file == shipped_params(CELL_PARAMS) for s in specs)
    _check_file_against_graph(tmp_path, CELL_PARAMS, specs)


def test_a_qos_override_in_a_params_file_reaches_the_camera_subscription(tmp_path):
    """A best-effort driver: the file turns segmentation's colour subscription best-effort."""
    override = tmp_path / "best_effort.yaml"
    override.write_text(yaml.safe_dump({"/**/segmentation": {"ros__parameters": {
        "qos_overrides": {f"/{topics.COLOR_IMAGE}": {"subscription": {
            "reliability": "best_effort"}}}}}}))
    with ProcessGraph(tmp_path / "logs", isolated_test_env()) as g:
        g.start("segmentation", "ocmpc_perception", "segmentation", ros_args=[
            "--params-file", shipped_params(SIM_PARAMS), "--params-file", str(override)])
        probe = Probe(g.domain_id)
        try:
            def subscription(topic):
                infos = [i for i in probe.node.get_subscriptions_info_by_topic(f"/{topic}")
                         if i.node_name == "segmentation"]
                return infos[0] if infos else None

            # both discovered (graph discovery announces the node's endpoints one by one)
            probe.spin_until(lambda: subscription(topics.COLOR_IMAGE)
                             and subscription(topics.DEPTH_IMAGE), 60,
                             "segmentation's colour and depth subscriptions\n" + g.log(
                                 "segmentation"))
            colour, depth = subscription(topics.COLOR_IMAGE), subscription(topics.DEPTH_IMAGE)
            assert colour.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
            assert depth.qos_profile.reliability == ReliabilityPolicy.RELIABLE  # not overridden
        finally:
            probe.close()
        # params_dump writes what the running node has, with descriptions, as a loadable file
        dump = tmp_path / "dump.yaml"
        run = subprocess.run([str(resolve_executable("ocmpc_bringup", "params_dump")), "--out",
                              str(dump), "segmentation"], env=g.env, capture_output=True,
                             text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        dumped = load(dump)["segmentation"]
        assert dumped["method"] == "saturation" and dumped["frame_timeout_s"] == 1.0
        assert "# how object pixels are found in camera frames" in dump.read_text()
