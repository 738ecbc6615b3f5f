"""/diagnostics over DDS: every node of the demo graph reports its health there, and a camera that
stops turns segmentation's entry WARN within 2 s. Real processes."""

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import topics

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph


def test_every_node_reports_on_diagnostics_and_a_stalled_camera_turns_warn(tmp_path):
    env = isolated_test_env()
    specs = demo_graph(seed=1, max_steps=3, camera={"camera": "model", "noise": "none"},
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
                                       topics.RELIABLE_QOS)
        logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-800:]}" for n in g.procs)  # noqa: E731
        try:
            probe.spin_until(lambda: names <= set(entries), 90,
                             f"an entry from each of {sorted(names)}")
            seg = lambda: entries["segmentation"][-1][1]  # noqa: E731
            probe.spin_until(lambda: seg().level == DiagnosticStatus.OK, 30,
                             "segmentation OK while frames arrive")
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
