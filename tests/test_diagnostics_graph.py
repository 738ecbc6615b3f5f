"""Bring-up checks over DDS on the demo graph: every node reports its health on /diagnostics, and a
camera that stops turns segmentation's entry WARN within 2 s; parameters set at runtime are either
applied (the planner's CEM samples: the next plan searches with them) or refused with a reason.
Real processes."""

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph


def test_every_node_reports_on_diagnostics_and_a_stalled_camera_turns_warn(tmp_path):
    env = isolated_test_env()
    specs = demo_graph(seed=1, max_steps=6, camera={"camera": "model", "noise": "none"},
                       planner={"compile": False})
    names = {s.name for s in specs}
    with ProcessGraph(tmp_path, env) as g:
        g.start_all(specs)
        probe = Probe(g.domain_id)
        entries: dict[str, list[tuple[float, DiagnosticStatus]]] = {}

        def store(msg: DiagnosticArray) -> None:
            for status in msg.status:
                entries.setdefault(status.name, []).append((time.monotonic(), status))

        probe.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, store,
                                       qos.RELIABLE_QOS)
        probe.watch(DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS)
        logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-800:]}" for n in g.procs)  # noqa: E731
        try:
            # runtime parameters first, while the episode has barely begun
            def set_(node: str, name: str, value: ParameterValue):
                return probe.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(
                    parameters=[Parameter(name=name, value=value)]), timeout_s=60,
                    resend_s=5.0).results[0]

            integer = lambda v: ParameterValue(type=ParameterType.PARAMETER_INTEGER,  # noqa: E731
                                               integer_value=v)
            text = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="other")
            refused = set_("planner", "forward_model", text)
            assert not refused.successful and "read-only while planner runs" in refused.reason
            refused = set_("segmentation", "method", text)
            assert not refused.successful and "read-only" in refused.reason, refused.reason
            refused = set_("planner", "elites", integer(500))  # more elites than samples
            assert not refused.successful and "elites <= samples" in refused.reason, refused
            refused = set_("planner", "samples", integer(1))  # below the parameter's range
            assert not refused.successful, refused
            assert set_("planner", "samples", integer(64)).successful
            n = len(probe.history.get(topics.PLANNER_STATUS, []))

            def searched() -> list[str]:
                return [v["samples"] for s in probe.history.get(topics.PLANNER_STATUS, [])[n:]
                        if "samples" in (v := {kv.key: kv.value for kv in s.values})]

            probe.spin_until(lambda: "64" in searched(), 90, "a plan with 64 samples")
            # the default searches 200; at most the plan under way when the set came used it
            assert searched().index("64") <= 1 and "200" not in searched()[
                searched().index("64"):], searched()

            probe.spin_until(lambda: names <= set(entries), 90,
                             f"an entry from each of {sorted(names)}")
            seg = lambda: entries["segmentation"][-1][1]  # noqa: E731
            counted = lambda: {kv.key: kv.value for kv in seg().values}.get("objects")  # noqa: E731
            # two objects that a push left touching are one blob for a frame or two: wait for an
            # OK entry that counts both
            probe.spin_until(lambda: seg().level == DiagnosticStatus.OK and counted() == "2", 30,
                             "segmentation OK with both objects while frames arrive")
            values = {kv.key: kv.value for kv in seg().values}
            assert float(values["frame_age_s"]) < 1.0 and values["objects"] == "2", values
            executor = {kv.key for kv in entries["push_executor"][-1][1].values}
            assert {"joint_state_age_s", "done", "rejected"} <= executor, executor
            assert all(s.hardware_id for _, s in (entries[n][-1] for n in names)), entries
            # the camera stops (the bridge is its driver here)
            g.kill("sim_bridge")
            killed = time.monotonic()
            probe.spin_until(lambda: any(t > killed and s.level == DiagnosticStatus.WARN
                                         for t, s in entries["segmentation"]), 5,
                             "segmentation's WARN")
            warn_t, warn = next((t, s) for t, s in entries["segmentation"]
                                if t > killed and s.level == DiagnosticStatus.WARN)
            print(f"segmentation WARN {warn_t - killed:.2f} s after the camera stopped: "
                  f"{warn.message}")
            assert warn_t - killed <= 2.0 and "no camera frames" in warn.message, warn.message
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{logs()}") from None
        finally:
            probe.close()
