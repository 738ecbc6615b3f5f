"""Two cells in one ROS domain: the same graph started twice, in /cell_a and /cell_b (every graph
name is relative), each reaches its own goal and neither hears the other's pushes. Real
processes over DDS."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import msg_to_poses
from ocmpc_recording.episode_bag import bag_topics
from ocmpc_sim_bridge.goal_publisher_node import SIM_GOAL_POSES

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph
CELLS = {"/cell_a": 1, "/cell_b": 2}  # namespace -> scene seed


def test_two_namespaced_graphs_in_one_domain_each_reach_their_goal_and_hear_only_themselves(
        tmp_path):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        for ns, seed in CELLS.items():
            for spec in demo_graph(seed=seed, goal_distance_m=0.05, max_steps=15, robot="finger",
                                   camera={"camera": "model", "noise": "none"},
                                   # the bridge, the episode recorder and this probe
                                   planner={"compile": False, "push_subscribers": 3},
                                   namespace=ns, record=str(tmp_path / f"bag_{ns[1:]}")):
                g.start_spec(spec, f"{ns[1:]}_{spec.name}")
        probe = Probe(g.domain_id)
        name = topics.resolved
        for ns in CELLS:
            probe.watch_all([(PoseArray, name(topics.PUSH, ns), qos.RELIABLE_QOS),
                             (DiagnosticStatus, name(topics.PUSH_STATUS, ns), qos.RELIABLE_QOS),
                             (DiagnosticStatus, name(topics.PLANNER_STATUS, ns),
                              qos.RELIABLE_QOS),
                             (PoseArray, name(topics.SIM_OBJECT_POSES, ns), qos.RELIABLE_QOS),
                             (PoseArray, name(SIM_GOAL_POSES, ns), qos.LATCHED_QOS)])
        probe.watch(PoseArray, topics.PUSH, qos.RELIABLE_QOS)  # the root namespace's
        logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-600:]}" for n in g.procs)  # noqa: E731

        def state(ns: str) -> str | None:
            s = probe.latest.get(name(topics.PLANNER_STATUS, ns))
            return None if s is None else {kv.key: kv.value for kv in s.values}.get("state")

        try:
            probe.spin_until(lambda: all(state(ns) in ("done", "failed") for ns in CELLS), 300,
                             "both planners to finish")
            probe.spin(1.0)  # the last answers and poses
            for ns in CELLS:
                goal = msg_to_poses(probe.latest[name(SIM_GOAL_POSES, ns)])[0]
                end = msg_to_poses(probe.latest[name(topics.SIM_OBJECT_POSES, ns)])[0]
                after = np.linalg.norm(end[:, :2] - goal[:, :2], axis=1)
                pushes = len(probe.history[name(topics.PUSH, ns)])
                answers = len(probe.history.get(name(topics.PUSH_STATUS, ns), []))
                print(f"{ns}: {state(ns)} after {pushes} pushes, to goal {after.round(3)} m")
                assert state(ns) == "done" and after.max() < 0.02, (ns, after)
                assert answers == pushes, (ns, answers, pushes)  # its bridge, its pushes only
            assert topics.PUSH not in probe.history, "a push on the root namespace's topic"
            # each cell's episode recorder kept its own cell's topics, not the other's
            for ns in CELLS:
                g.stop(f"{ns[1:]}_episode_recorder")  # closes its bag
                recorded = {t.topic for t in bag_topics(tmp_path / f"bag_{ns[1:]}")}
                other = next(o for o in CELLS if o != ns)
                assert name(topics.PUSH, ns) in recorded, (ns, sorted(recorded))
                assert not [t for t in recorded if t.startswith(other + "/")], (ns, recorded)
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{logs()}") from None
        finally:
            probe.close()
