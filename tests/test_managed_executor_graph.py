"""push_executor as a managed (lifecycle) node, over DDS with the simulated arm: unconfigured it
takes no pushes, inactive it answers each one and moves nothing, deactivated mid-push it stops the
arm and answers, active it pushes; killed, it is respawned (ProcessGraph's supervision, as
launch's respawn) and, configured and activated again, serves the next push; while a second node
publishes on the push topic it rejects every push, naming it, and serves again once it left."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ocmpc_bringup.demo_graph import NodeSpec
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import push_to_msg
from ocmpc_sawyer.joint_messages import joint_positions
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = pytest.mark.graph


def _state(probe) -> int:
    return probe.call(GetState, "/push_executor/get_state", GetState.Request(),
                      timeout_s=30.0, resend_s=2.0).current_state.id  # idempotent: resent


def _transition(probe, transition: int) -> None:
    reply = probe.call(ChangeState, "/push_executor/change_state",
                       ChangeState.Request(transition=Transition(id=transition)))
    assert reply.success, f"transition {transition} refused"


def _health(probe) -> str:
    """The executor's latest /diagnostics message ("ready" once it takes pushes)."""
    for array in reversed(probe.history.get(topics.DIAGNOSTICS, [])):
        for status in array.status:
            if status.name.endswith("push_executor"):
                return status.message
    return ""


def _q(probe) -> np.ndarray:
    return joint_positions(probe.latest[topics.JOINT_STATES], list(JOINT_NAMES))


def test_only_an_active_executor_moves_the_arm_and_a_respawned_one_serves_again(tmp_path):
    executor = NodeSpec("push_executor", "ocmpc_sawyer", "push_executor",
                        {"autostart": False, "speed_ratio": 0.15}, respawn_delay_s=1.0)
    bridge = NodeSpec("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", {
        "robot": "sawyer", "n_objects": 1, "shapes": "cylinder", "publish_rate_hz": 5.0},
        respawn_delay_s=None)
    with ProcessGraph(tmp_path, isolated_test_env(), respawn=True) as g:
        g.start("sim_bridge", bridge.package, bridge.executable,
                ros_args=FAST_CAMERA + bridge.ros_args())
        g.start_spec(executor)
        probe = Probe(g.domain_id)
        try:
            probe.watch_all([(DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
                             (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS)])
            probe.watch_stream(JointState, topics.JOINT_STATES)
            probe.watch(DiagnosticArray, topics.DIAGNOSTICS, qos.RELIABLE_QOS)
            publisher = probe.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
            probe.spin_until(lambda: topics.SIM_OBJECT_POSES in probe.latest
                             and topics.JOINT_STATES in probe.latest, 60, "the bridge")
            obj = probe.latest[topics.SIM_OBJECT_POSES].poses[0].position
            away = np.array([obj.x, obj.y + (-0.12 if obj.y > 0 else 0.12)])  # touches nothing

            def push(start, end, during=None):
                n = len(probe.history.get(topics.PUSH_STATUS, []))
                header = Header(stamp=probe.node.get_clock().now().to_msg(),
                                frame_id=topics.BASE_FRAME)
                publisher.publish(push_to_msg(np.array(start), np.array(end), 0.0, header))
                if during is not None:
                    during()
                probe.spin_until(lambda: len(probe.history.get(topics.PUSH_STATUS, [])) > n, 60,
                                 "a push status:\n" + g.log("push_executor")[-3000:])
                return probe.history[topics.PUSH_STATUS][-1]

            # unconfigured: no subscription to the push topic at all
            assert _state(probe) == State.PRIMARY_STATE_UNCONFIGURED
            probe.spin(1.0)
            assert publisher.get_subscription_count() == 0
            # inactive: answered, nothing moves
            _transition(probe, Transition.TRANSITION_CONFIGURE)
            probe.spin_until(lambda: publisher.get_subscription_count() >= 1, 30,
                             "the executor taking pushes:\n" + g.log("push_executor"))
            q0 = _q(probe)
            status = push(away, away + [0.04, 0.0])
            assert (status.level, status.message) == (
                DiagnosticStatus.WARN, "not executed: executor inactive"), status
            probe.spin(1.0)
            assert np.abs(_q(probe) - q0).max() < 1e-3, "the arm moved while inactive"

            # active, then deactivated mid-push: the goal is cancelled, the arm stops there
            _transition(probe, Transition.TRANSITION_ACTIVATE)

            def deactivate_once_moving():
                probe.spin_until(lambda: np.abs(_q(probe) - q0).max() > 0.05, 30, "the arm")
                _transition(probe, Transition.TRANSITION_DEACTIVATE)

            status = push(away, away + [0.04, 0.0], during=deactivate_once_moving)
            assert (status.level, status.message) == (
                DiagnosticStatus.WARN, "not executed: executor deactivated mid-push"), status
            probe.spin(1.5)  # the hold settles
            stopped = _q(probe)
            probe.spin(1.5)
            assert np.abs(_q(probe) - stopped).max() < 0.01, "the arm went on after the cancel"
            assert np.abs(stopped - q0).max() > 0.05  # stopped on the way, not back at park

            # killed: started again by the supervisor (as launch's respawn does), then
            # configured and activated as a lifecycle manager would (autostart:=false here)
            g.crash("push_executor")
            probe.spin_until(lambda: g.restarts.get("push_executor", 0) == 1, 30, "a respawn")
            assert _state(probe) == State.PRIMARY_STATE_UNCONFIGURED  # the new process answers
            _transition(probe, Transition.TRANSITION_CONFIGURE)
            _transition(probe, Transition.TRANSITION_ACTIVATE)
            probe.spin_until(lambda: _health(probe).startswith("ready"), 60,
                             "the respawned executor ready")
            # a second node publishing on the push topic (a stray script): every push rejected,
            # naming it, nothing moves; served again once it has left
            stray = Probe(g.domain_id, "stray_script")
            try:
                stray.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
                # the executor's own view of the graph (its discovery, not the probe's): its
                # /diagnostics entry says so before any push
                # (by name once discovery has named it: an endpoint may come before its name)
                probe.spin_until(lambda: _health(probe).startswith("every push rejected")
                                 and "/stray_script" in _health(probe), 30,
                                 "the executor seeing the stray publisher")
                q0 = _q(probe)
                status = push(away, away + [0.04, 0.0])
                assert (status.level, status.message) == (
                    DiagnosticStatus.ERROR, "rejected: 2 nodes publish on /ocmpc/push: "
                    "/stray_script, /test_probe (one planner at a time)"), status
                probe.spin(1.0)
                assert np.abs(_q(probe) - q0).max() < 1e-3, "the arm moved beside a stray"
            finally:
                stray.close()
            probe.spin_until(lambda: _health(probe) == "ready", 30,
                             "the executor seeing the stray publisher leave")
            status = push(away, away + [0.04, 0.0])
            assert (status.level, status.message) == (DiagnosticStatus.OK, "done"), (
                status, g.log("push_executor")[-3000:])
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
