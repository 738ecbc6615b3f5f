"""The push executor (issue 13): its core without ROS, and the node driving the simulated arm
over DDS (push -> IK -> JointTrajectory -> the bridge's arm -> joint states -> status)."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from ocmpc_sawyer.push_execution import NotStarted, PushExecution
from ocmpc_sawyer.push_path import Unreachable
from std_msgs.msg import Header

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import topics
from ocmpc_core.pose_messages import push_to_msg
from ocmpc_core.push_envelope import PushEnvelope, PushRejected
from ocmpc_core.stamps import FRAME_STAMP, PUSH_STAMP

from ros_probe import FAST_CAMERA, Probe, isolated_test_env


@pytest.fixture(scope="module")
def execution():
    return PushExecution(PushEnvelope(), 0.0)


def test_the_core_refuses_before_sending_anything(execution):
    park = execution.park_q
    with pytest.raises(PushRejected):
        execution.start([0.6, 0.0], [0.7, 0.0], park, 0.0, 0.0)  # 10 cm: past the envelope
    with pytest.raises(NotStarted, match="no fresh joint state"):
        execution.start([0.6, 0.0], [0.63, 0.0], park, 2.0, 0.0)
    with pytest.raises(NotStarted, match="none received"):
        execution.start([0.6, 0.0], [0.63, 0.0], None, float("inf"), 0.0)
    far = PushExecution(PushEnvelope(x_max=1.8), 0.0, ik=execution.ik)
    with pytest.raises(Unreachable):
        far.start([1.7, 0.0], [1.72, 0.0], park, 0.0, 0.0)
    assert execution.motion is None and far.motion is None


def test_the_core_reports_done_timeout_and_stale_joint_states(execution):
    motion = execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, 100.0)
    with pytest.raises(NotStarted, match="still being executed"):
        execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, 100.0)
    end = 100.0 + motion.times[-1]
    assert execution.check(motion.positions[motion.stroke], 0.01, 100.5) is None  # under way
    assert execution.check(motion.target, 0.01, end + 0.01) == "done"
    # a trajectory the arm never followed (refused): parked all along is not "done"
    execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, 150.0)
    assert execution.check(execution.park_q, 0.01, 150.0 + motion.times[-1] + 0.1) is None
    late = 150.0 + motion.times[-1] + execution.config.timeout_margin_s + 0.1
    assert "never reached the stroke" in execution.check(execution.park_q, 0.01, late)
    execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, 200.0)
    assert execution.check(motion.positions[motion.stroke], 0.01, 201.0) is None
    assert "did not arrive" in execution.check(motion.positions[0], 0.01, 200.0 + end)
    execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, 300.0)
    assert "stale" in execution.check(motion.positions[0], 1.0, 301.0)
    assert execution.motion is None


@pytest.mark.graph
def test_the_executor_pushes_with_the_simulated_arm_through_the_graph(tmp_path):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=FAST_CAMERA + [
            "-p", "robot:=sawyer", "-p", "n_objects:=1", "-p", "shapes:=cylinder",
            "-p", "publish_rate_hz:=2.0"])
        g.start("push_executor", "ocmpc_sawyer", "push_executor")
        probe = Probe(g.domain_id)
        try:
            probe.watch_all([(DiagnosticStatus, topics.PUSH_STATUS, topics.RELIABLE_QOS),
                             (PoseArray, topics.SIM_OBJECT_POSES, topics.RELIABLE_QOS)])
            publisher = probe.node.create_publisher(PoseArray, topics.PUSH, topics.RELIABLE_QOS)
            probe.spin_until(lambda: probe.node.count_subscribers(topics.PUSH) >= 1
                             and topics.SIM_OBJECT_POSES in probe.latest, 90,
                             "the executor:\n" + g.log("push_executor") + g.log("sim_bridge"))
            probe.spin(1.0)  # joint states reach the executor
            obj = probe.latest[topics.SIM_OBJECT_POSES].poses[0].position
            answers = []

            def push(start, end):
                header = Header(stamp=probe.node.get_clock().now().to_msg(),
                                frame_id=topics.BASE_FRAME)
                msg = push_to_msg(np.array(start), np.array(end), 0.0, header)
                publisher.publish(msg)
                n = len(probe.history.get(topics.PUSH_STATUS, []))
                probe.spin_until(lambda: len(probe.history.get(topics.PUSH_STATUS, [])) > n, 60,
                                 "a push status:\n" + g.log("push_executor"))
                status = probe.history[topics.PUSH_STATUS][-1]
                values = {kv.key: kv.value for kv in status.values}
                answers.append((status, values))
                return status, values

            # a push from behind the object through its centre: done, the object moved
            status, values = push([obj.x - 0.07, obj.y], [obj.x - 0.02, obj.y])
            assert status.level == DiagnosticStatus.OK and status.message == "done", status
            assert PUSH_STAMP in values and FRAME_STAMP in values
            probe.spin(1.0)
            moved = probe.latest[topics.SIM_OBJECT_POSES].poses[0].position
            assert moved.x - obj.x > 0.005, (obj, moved)
            # past the envelope: rejected, nothing moves
            status, _ = push([0.6, 0.0], [0.7, 0.0])
            assert status.level == DiagnosticStatus.ERROR and "rejected" in status.message
            assert g.procs["push_executor"].poll() is None and g.procs["sim_bridge"].poll() is None
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
