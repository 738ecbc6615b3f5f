"""The whole graph as separate processes over real DDS: sim_bridge, segmentation, tracker, planner,
and a goal image from the goal publisher. At least one object must get measurably closer to its
goal.
"""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import msg_to_poses
from ocmpc_sim_bridge.goal_publisher_node import SIM_GOAL_POSES

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph


def test_closed_loop_through_the_graph(tmp_path, cell):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        # two push subscribers, the executor and this probe: the episode waits for the probe
        g.start_all(demo_graph(seed=3, n_objects=2, goal_distance_m=0.08, max_steps=5,
                               planner={"push_subscribers": 2}))
        probe = Probe(g.domain_id)
        try:
            probe.watch_all(
                [
                    (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
                    (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
                    (PoseArray, SIM_GOAL_POSES, qos.LATCHED_QOS),
                    (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
                ]
            )
            probe.spin_until(
                lambda: {topics.SIM_OBJECT_POSES, SIM_GOAL_POSES} <= set(probe.latest),
                60,
                "the scene",
            )
            goal, _ = msg_to_poses(probe.latest[SIM_GOAL_POSES])
            # the bridge's first scene, reproduced here: the bridge may have answered a push by
            # the time this probe hears its first /sim/object_poses
            cell.reset(seed=3, n_objects=2)
            start = cell.poses()

            def finished():
                s = probe.latest.get(topics.PLANNER_STATUS)
                return s is not None and {kv.key: kv.value for kv in s.values}.get("state") in (
                    "done",
                    "failed",
                )

            logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-1500:]}" for n in g.procs)  # noqa: E731
            try:
                probe.spin_until(finished, 240, "the planner to finish")
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n{logs()}") from None
            end, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
            before = np.linalg.norm(start[:, :2] - goal[:, :2], axis=1)
            after = np.linalg.norm(end[:, :2] - goal[:, :2], axis=1)
            steps = len([s for s in probe.history[topics.PLANNER_STATUS]])
            print(
                f"distance to goal per object {before.round(3)} -> {after.round(3)} m in "
                f"{steps - 1} pushes"
            )
            assert (before - after).max() > 0.02, (
                f"no object got 2 cm closer: {before} -> {after}\n{logs()}"
            )
            # the planner served before its background compile was done: every push's status
            # says which rollout planned it, and the first push logged its latency
            rollouts = [{kv.key: kv.value for kv in st.values}.get("rollout")
                        for st in probe.history[topics.PLANNER_STATUS]]
            rollouts = [r for r in rollouts if r is not None]
            assert rollouts and set(rollouts) <= {"eager", "compiled"}, rollouts
            assert "first push planned" in g.log("planner"), logs()
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
