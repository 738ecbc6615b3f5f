"""A keep-out object through the graph (issue 27): the planner told `keep_out:=1` publishes where
it estimates that object before each push, and no push it sends comes within the radius of it —
checked over DDS against the planner's zones and the simulator's true poses. Real processes.

Only object 1's goal counts (`goal_objects:=1`), so a planner that ignored the keep-out would push
it directly: the same graph without `keep_out` sent strokes 0.049 and 0.021 m from it (measured).
"""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.keep_out import stroke_clearance
from ocmpc_core.pose_messages import msg_to_poses, push_from_msg
from ocmpc_core.stamps import seconds

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph

RADIUS_M = 0.07  # the shared keep_out_radius_m of sim.yaml


def test_the_planner_keeps_every_push_clear_of_the_keep_out_object(tmp_path):
    env = isolated_test_env()
    specs = demo_graph(seed=2, max_steps=4, robot="finger",
                       camera={"camera": "model", "noise": "none"},
                       planner={"compile": False, "keep_out": "1", "goal_objects": "1",
                                "push_subscribers": 2})
    with ProcessGraph(tmp_path, env) as g:
        g.start_all(specs)
        probe = Probe(g.domain_id)
        probe.watch_all([(PoseArray, topics.KEEP_OUT, qos.LATCHED_QOS),
                         (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
                         (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
                         (DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS)])
        logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-800:]}" for n in g.procs)  # noqa: E731
        try:
            probe.spin_until(lambda: len(probe.history.get(topics.PUSH_STATUS, [])) >= 3, 120,
                             "three pushes answered:\n" + logs())
        finally:
            probe.close()
    zones = {round(seconds(m.header.stamp), 6): msg_to_poses(m)[0][:, :2]
             for m in probe.history[topics.KEEP_OUT]}
    truth = [(seconds(m.header.stamp), msg_to_poses(m)[0][:, :2])
             for m in probe.history[topics.SIM_OBJECT_POSES]]
    for push in probe.history[topics.PUSH][:3]:
        t = seconds(push.header.stamp)
        zone = zones[round(t, 6)]  # sent with the same stamp, before the push
        assert zone.shape == (1, 2)
        start, end = push_from_msg(push)
        assert stroke_clearance(start, end, zone)[0] >= RADIUS_M  # the planner's own check
        # the zone is where one object truly is (the goal's object 1), within tracking error,
        # and that object stays clear of the stroke too
        before = [p for s, p in truth if s <= t + 1e-6]
        objects = before[-1] if before else truth[0][1]
        nearest = objects[np.argmin(np.linalg.norm(objects - zone, axis=1))]
        assert np.linalg.norm(nearest - zone[0]) < 0.015, (nearest, zone)
        assert stroke_clearance(start, end, nearest[None])[0] >= RADIUS_M - 0.015
    answers = [s.message for s in probe.history[topics.PUSH_STATUS][:3]]
    assert not any("keep-out" in a for a in answers), answers  # the executor agreed
