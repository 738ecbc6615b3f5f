"""The sim bridge as the robot (robot:=sawyer, issue 13), over DDS: joint states at >= 50 Hz, a
joint trajectory followed to its end, one that breaks a joint limit refused with nothing moving."""

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_sawyer.finger_ik import FingerIK
from ocmpc_sawyer.joint_messages import joint_positions, trajectory_to_msg
from ocmpc_sawyer.joint_trajectory import time_path
from ocmpc_sawyer.push_execution import ExecutorConfig
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES, UPPER

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = pytest.mark.graph


def test_the_bridge_follows_joint_trajectories_and_refuses_one_past_a_limit(tmp_path):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge",
                ros_args=FAST_CAMERA + ["-p", "robot:=sawyer", "-p", "n_objects:=1"])
        probe = Probe(g.domain_id)
        try:
            probe.watch_stream(JointState, topics.JOINT_STATES)
            probe.watch(DiagnosticStatus, topics.SIM_ARM_STATUS, qos.RELIABLE_QOS)
            publisher = probe.node.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                    qos.RELIABLE_QOS)
            probe.spin_until(lambda: len(probe.history.get(topics.JOINT_STATES, [])) > 5, 60,
                             "joint states:\n" + g.log("sim_bridge"))
            n0 = len(probe.history[topics.JOINT_STATES])
            probe.spin(2.0)
            rate = probe.publications(topics.JOINT_STATES, n0).rate_hz()  # the bridge's own
            assert rate >= 50, f"joint states at {rate:.0f} Hz"
            probe.spin_until(lambda: probe.node.count_subscribers(topics.JOINT_TRAJECTORY), 30,
                             "the bridge's trajectory subscription")
            park = joint_positions(probe.latest[topics.JOINT_STATES], list(JOINT_NAMES))
            target = FingerIK().solve(np.array([0.6, 0.1, 0.15]), seed=park)
            assert target.reached
            path = np.vstack([park[None], target.q[None]])
            times = time_path(path, speed_ratio=0.5)[1:]
            header = Header(stamp=probe.node.get_clock().now().to_msg())
            publisher.publish(trajectory_to_msg(list(JOINT_NAMES), times, target.q[None], header))

            def status(text: str) -> DiagnosticStatus | None:
                return next((s for s in probe.history.get(topics.SIM_ARM_STATUS, [])
                             if text in s.message), None)

            probe.spin_until(lambda: status("trajectory done"), 60,
                             "the trajectory's end:\n" + g.log("sim_bridge"))
            probe.spin(0.3)
            reached = joint_positions(probe.latest[topics.JOINT_STATES], list(JOINT_NAMES))
            assert np.abs(reached - target.q).max() < 0.01, (reached, target.q)
            done = {kv.key: kv.value for kv in status("trajectory done").values}
            assert done["trajectories"] == "1" and done["link_contacts"] == "0", done
            # past right_j0's upper limit: refused, nothing moves
            beyond = reached.copy()
            beyond[0] = UPPER[0] + 0.2
            publisher.publish(trajectory_to_msg(list(JOINT_NAMES), [5.0], beyond[None], header))
            probe.spin_until(lambda: status("rejected"), 30, "the refusal")
            assert "right_j0" in status("rejected").message
            probe.spin(0.5)
            still = joint_positions(probe.latest[topics.JOINT_STATES], list(JOINT_NAMES))
            assert np.abs(still - reached).max() < 1e-3
            assert g.procs["sim_bridge"].poll() is None
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def test_joint_states_keep_time_while_kinect_hd_frames_render(tmp_path):
    """hd + noise: ~0.5 s a frame here, which once stalled /joint_states past the push
    executor's 0.5 s staleness limit at every frame (most pushes of an hd demo not executed).
    Asked: no gap between two joint states published one after the other reaches that limit,
    and at most one exceeds half of it in 4 s. Judged by the bridge's own publication sequence
    numbers: a probe held up under the suite's load (its worker's garbage collection, the CPU)
    misses states, which read as the bridge's gap when only stamps were compared ("347 joint
    states in 4 s, longest gap 0.540 s": ~50 states this probe dropped, not a stall)."""
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge",
                ros_args=["-p", "camera:=kinect2_hd", "-p", "noise:=kinect2",
                          "-p", "robot:=sawyer", "-p", "n_objects:=1"])
        probe = Probe(g.domain_id)
        try:
            probe.watch_stream(JointState, topics.JOINT_STATES)
            probe.watch(CameraInfo, topics.COLOR_INFO, qos.SENSOR_QOS)
            probe.spin_until(lambda: len(probe.history.get(topics.COLOR_INFO, [])) >= 2, 60,
                             "hd frames:\n" + g.log("sim_bridge"))
            n0 = len(probe.history[topics.JOINT_STATES])
            frames0 = len(probe.history[topics.COLOR_INFO])
            probe.spin(2.0)
            time.sleep(0.6)  # this probe held up, as a loaded test worker is: it misses nothing
            probe.spin(1.4)
            frames = len(probe.history[topics.COLOR_INFO]) - frames0
            states = probe.publications(topics.JOINT_STATES, n0)
            assert frames >= 4, f"{frames} hd frames in 4 s"
            said = (f"{states.published} joint states published in 4 s ({states.missed} not "
                    f"received), longest gap {states.longest_gap_s():.3f} s while {frames} "
                    "frames rendered")
            assert states.published > 150 and states.missed < 20, said
            assert states.longest_gap_s() < ExecutorConfig.stale_s, said
            slow = states.gaps_over(ExecutorConfig.stale_s / 2)
            assert len(slow) <= 1, f"gaps over {ExecutorConfig.stale_s / 2} s: {slow}; {said}"
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
