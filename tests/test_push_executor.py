"""The push executor (issue 13): its core without ROS, and the node driving the simulated arm
over DDS (push -> IK -> JointTrajectory -> the bridge's arm -> joint states -> status)."""

from contextlib import contextmanager

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import push_to_msg
from ocmpc_core.push_answer import FRAME_STAMP, PUSH_STAMP
from ocmpc_core.push_envelope import PushEnvelope, PushRejected
from ocmpc_sawyer.push_execution import ExecutorConfig, NotStarted, PushExecution, StaleWatch
from ocmpc_sawyer.push_path import Unreachable
from ocmpc_sawyer.start_check import StartOnObject, StartUnknown, check_start, occupied_share

from ros_probe import FAST_CAMERA, Probe, isolated_test_env


@pytest.fixture(scope="module")
def execution():
    return PushExecution(PushEnvelope(), 0.0, ExecutorConfig(start_check=None))


@pytest.mark.parametrize("camera,noise", [("kinect2_qhd", "kinect2"), ("kinect2_sd", "none")])
def test_the_start_check_finds_objects_in_a_rendered_depth_frame(camera, noise):
    """Depth from MuJoCo (with Kinect noise): a start on an object is refused, one beside it or
    just behind a tall object as the camera sees it is not."""
    from ocmpc_sim_bridge.camera_presets import cell_config
    from ocmpc_sim_bridge.push_cell import PushCell
    from ocmpc_sim_bridge.sensor_noise import noise_preset, noisy_depth

    cell = PushCell(cell_config(camera))
    try:
        cell.reset(0, 1, ("cylinder",), poses=np.array([[0.6, 0.05, 0.0]]))
        depth = cell.render(segmentation=False).depth
        depth = noisy_depth(depth, noise_preset(noise), np.random.default_rng(0))
        cam = cell.camera
        assert occupied_share(depth, cam, 0.0, [0.6, 0.05]) > 0.9
        with pytest.raises(StartOnObject, match="lies on an object"):
            check_start(depth, cam, 0.0, [0.605, 0.05])
        for free in ([0.6, 0.12], [0.6, -0.05], [0.66, 0.05], [0.54, 0.05]):  # around it
            check_start(depth, cam, 0.0, free)
        with pytest.raises(StartUnknown, match="outside the camera's view"):
            check_start(depth, cam, 0.0, [3.0, 2.0])
    finally:
        cell.close()


def test_the_core_needs_a_depth_frame_when_it_checks_starts(execution):
    checking = PushExecution(PushEnvelope(), 0.0, ik=execution.ik)
    with pytest.raises(NotStarted, match="no fresh depth frame"):
        checking.start([0.6, 0.0], [0.63, 0.0], checking.park_q, 0.0, 0.0)
    assert checking.motion is None


def test_the_core_refuses_before_sending_anything(execution):
    park = execution.park_q
    with pytest.raises(PushRejected):
        execution.start([0.6, 0.0], [0.7, 0.0], park, 0.0, 0.0)  # 10 cm: past the envelope
    with pytest.raises(NotStarted, match="no fresh joint state"):
        execution.start([0.6, 0.0], [0.63, 0.0], park, 2.0, 0.0)
    with pytest.raises(NotStarted, match="none received"):
        execution.start([0.6, 0.0], [0.63, 0.0], None, float("inf"), 0.0)
    far = PushExecution(PushEnvelope(x_max=1.8), 0.0, execution.config, ik=execution.ik)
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


def test_with_the_action_the_controllers_result_decides_and_the_joint_states_cross_check(
        execution):
    from ocmpc_sawyer.trajectory_goal import PATH_TOLERANCE_VIOLATED, SUCCESSFUL

    def started(at: float):
        return execution.start([0.6, 0.0], [0.63, 0.0], execution.park_q, 0.0, at,
                               by_result=True)

    motion = started(100.0)
    end = 100.0 + motion.times[-1]
    execution.check(motion.positions[motion.stroke], 0.01, 101.0)  # seen at the stroke
    assert execution.check(motion.target, 0.01, end + 0.5) is None  # parked: the result says
    assert execution.finish(SUCCESSFUL, "", motion.target) == "done"
    started(200.0)
    assert execution.finish(PATH_TOLERANCE_VIOLATED, "right_j1 0.2 rad off its path",
                            motion.positions[0]) == ("the controller aborted the trajectory: "
                                                     "PATH_TOLERANCE_VIOLATED: right_j1 0.2 rad "
                                                     "off its path")
    started(300.0)  # success reported, the arm elsewhere: not done
    assert "the joint states say otherwise" in execution.finish(SUCCESSFUL, "",
                                                                motion.positions[0])
    started(400.0)  # no result ever: the watch gives up after the margin
    late = 400.0 + motion.times[-1] + execution.config.timeout_margin_s + 0.1
    assert "no result from the controller" in execution.check(motion.target, 0.01, late)
    assert execution.motion is None


def test_joint_states_are_stale_only_when_two_ticks_in_a_row_see_nothing_new():
    watch = StaleWatch()
    assert watch.may_judge(0.02, 0.5, 10.0)  # fresh: judged now
    assert not watch.may_judge(0.7, 0.5, 10.0)  # the node was held up: newer ones may wait
    assert not watch.stale  # what diagnostics report: not stale yet either
    assert watch.may_judge(0.01, 0.5, 10.69)  # they did: fresh, judged
    assert not watch.may_judge(0.6, 0.5, 10.69)
    assert not watch.may_judge(0.65, 0.5, 10.7)  # one arrived between the ticks, stale again
    assert watch.may_judge(0.7, 0.5, 10.7) and watch.stale  # nothing new since: stale
    assert watch.may_judge(0.01, 0.5, 10.75) and not watch.stale  # fresh again
    assert not StaleWatch().may_judge(float("inf"), 0.5, None)  # none yet: one tick's grace too
    never = StaleWatch()
    never.may_judge(float("inf"), 0.5, None)
    assert never.may_judge(float("inf"), 0.5, None)


def test_rclpy_runs_a_due_timer_before_the_messages_waiting_beside_it():
    """What StaleWatch is for: after the executor was held up, its first callback is the timer,
    with joint states queued behind it (rclpy's SingleThreadedExecutor)."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(isolated_test_env()["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("stale_order", context=context)
        order = []
        node.create_timer(0.05, lambda: order.append("timer"))
        sub = node.create_subscription(JointState, "joints", lambda m: order.append("state"),
                                       qos.SENSOR_QOS)
        pub = node.create_publisher(JointState, "joints", qos.SENSOR_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while sub.get_publisher_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(3):
            pub.publish(JointState())
        time.sleep(0.3)  # the node held up: the timer is due, the states are waiting
        order.clear()
        for _ in range(4):
            executor.spin_once(timeout_sec=0.5)
        assert order[:2] == ["timer", "state"], order
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_sent_velocities_stop_where_the_path_turns(execution):
    from ocmpc_sawyer.push_execution import motion_velocities

    motion = execution.start([0.6, 0.0], [0.64, 0.0], execution.park_q, 0.0, 0.0)
    execution.abandon()
    v = motion_velocities(motion, execution.park_q)
    stops = [0, motion.stroke, motion.stroke_end, len(v) - 2, len(v) - 1]
    assert np.all(v[stops] == 0.0)
    inner = motion.stroke + 1  # along the stroke: the segments' speed, not zero
    seg = (motion.positions[inner + 1] - motion.positions[inner - 1]) / (
        motion.times[inner + 1] - motion.times[inner - 1])
    assert np.abs(v[inner]).max() > 0 and np.allclose(v[inner], seg, atol=np.abs(seg).max())


@pytest.fixture(scope="module")
def default_executor(tmp_path_factory):
    """One graph for the tests of the default configuration (they run on one worker: their
    xdist_group); each reads where the object is now."""
    with executor_graph(tmp_path_factory.mktemp("executor"), [], []) as graph:
        yield graph


SHARED = pytest.mark.xdist_group("default_executor")


@pytest.mark.graph
@SHARED
def test_the_executor_pushes_with_the_simulated_arm_through_the_graph(default_executor):
    g, probe, push, _ = default_executor
    obj = _object_xy(probe)
    done_before = _trajectories(probe)
    # a push from behind the object through its centre: done, the object moved
    status, values = push(obj - [0.07, 0.0], obj - [0.02, 0.0])
    assert status.level == DiagnosticStatus.OK and status.message == "done", status
    assert PUSH_STAMP in values and FRAME_STAMP in values
    probe.spin(1.0)
    assert _object_xy(probe)[0] - obj[0] > 0.005, (obj, _object_xy(probe))
    # the arm counts the goal as a trajectory it followed (the demo's summary reads it)
    assert _trajectories(probe) == done_before + 1, probe.history.get(topics.SIM_ARM_STATUS)
    # past the envelope: rejected, nothing moves
    status, _ = push([0.6, 0.0], [0.7, 0.0])
    assert status.level == DiagnosticStatus.ERROR and "rejected" in status.message
    assert g.procs["push_executor"].poll() is None and g.procs["sim_bridge"].poll() is None


@contextmanager
def executor_graph(tmp_path, bridge_args: list[str], executor_args: list[str]):
    """The bridge as the arm with one cylinder, push_executor beside it, the probe watching;
    yields (graph, probe, push(start, end) -> (status, values), the object's xy); every process
    must exit cleanly afterwards."""
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        probe = Probe(g.domain_id)
        try:
            g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=FAST_CAMERA + [
                "-p", "robot:=sawyer", "-p", "n_objects:=1", "-p", "shapes:=cylinder",
                "-p", "publish_rate_hz:=5.0", *bridge_args])
            g.start("push_executor", "ocmpc_sawyer", "push_executor",
                    ros_args=["-p", "timeout_margin_s:=2.0", *executor_args])
            probe.watch_all([(DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
                             (DiagnosticStatus, topics.SIM_ARM_STATUS, qos.RELIABLE_QOS),
                             (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
                             (JointTrajectory, topics.JOINT_TRAJECTORY, qos.RELIABLE_QOS)])
            probe.watch_stream(JointState, topics.JOINT_STATES)
            publisher = probe.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
            # the executor takes pushes (it subscribes once it has joint states and depth) and
            # this probe's push publisher has matched it; the probe has matched every publisher
            # it asserts on
            probe.spin_until(lambda: publisher.get_subscription_count() >= 1
                             and topics.SIM_OBJECT_POSES in probe.latest
                             and probe.node.count_publishers(topics.SIM_ARM_STATUS) >= 1
                             and probe.node.count_publishers(topics.PUSH_STATUS) >= 1, 90,
                             "the executor:\n" + g.log("push_executor") + g.log("sim_bridge"))

            def push(start, end, during=None):
                header = Header(stamp=probe.node.get_clock().now().to_msg(),
                                frame_id=topics.BASE_FRAME)
                n = len(probe.history.get(topics.PUSH_STATUS, []))
                publisher.publish(push_to_msg(np.array(start), np.array(end), 0.0, header))
                if during is not None:
                    during()
                probe.spin_until(lambda: len(probe.history.get(topics.PUSH_STATUS, [])) > n, 60,
                                 "a push status:\n" + g.log("push_executor"))
                status = probe.history[topics.PUSH_STATUS][-1]
                return status, {kv.key: kv.value for kv in status.values}

            obj = probe.latest[topics.SIM_OBJECT_POSES].poses[0].position
            yield g, probe, push, np.array([obj.x, obj.y])
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def _trajectories(probe) -> int:
    """Trajectories the bridge's arm has followed, by its latest status (0 before any)."""
    statuses = probe.history.get(topics.SIM_ARM_STATUS, [])
    return int({kv.key: kv.value for kv in statuses[-1].values}["trajectories"]) if statuses \
        else 0


def _object_xy(probe) -> np.ndarray:
    p = probe.latest[topics.SIM_OBJECT_POSES].poses[0].position
    return np.array([p.x, p.y])


@pytest.mark.graph
def test_executor_faults_each_end_in_a_clear_status_and_nothing_else_moves(tmp_path):
    """Through the graph, with a controller offering only its topic (joint states decide): a
    start on the object (seen in depth), an unreachable push, joint states that stall mid-push
    (the bridge frozen): each a WARN naming why, no further trajectory sent, the object where it
    was; then the executor still serves a good push."""
    import os
    import signal

    # stale_s 1 s, not the default 0.5: twice in ~12 fresh-clone suites on this 2-core machine,
    # this test's last push (after the bridge's SIGCONT) was answered "joint states stale for
    # 0.6 s"; not reproduced alone or three at a time beside two busy loops (45 runs). The
    # frozen bridge stays frozen until the executor answers, whatever the limit.
    topic = ["-p", "workspace_x_max:=1.8", "-p", "controller_interface:=topic",
             "-p", "stale_s:=1.0"]
    with executor_graph(tmp_path, [], topic) as (g, probe, push, obj):
        sent = lambda: len(probe.history.get(topics.JOINT_TRAJECTORY, []))  # noqa: E731
        status, _ = push(obj, obj + [0.03, 0.0])  # the finger would land on the cylinder
        assert status.level == DiagnosticStatus.WARN and "lies on an object" in \
            status.message, status
        status, _ = push([1.7, 0.0], [1.72, 0.0])  # in the envelope, out of the arm's reach
        assert status.level == DiagnosticStatus.WARN and "unreachable" in status.message
        probe.spin(0.5)
        assert sent() == 0 and np.abs(_object_xy(probe) - obj).max() < 1e-3

        def freeze_bridge_mid_push():  # a driver that stops reporting (SIGSTOP), then back
            probe.spin_until(lambda: sent() == 1, 10, "the trajectory")
            probe.spin(1.0)
            os.kill(g.procs["sim_bridge"].pid, signal.SIGSTOP)

        away = obj + [0.0, -0.12 if obj[1] > 0 else 0.12]  # a push that touches nothing
        status, _ = push(away, away + [0.04, 0.0], during=freeze_bridge_mid_push)
        os.kill(g.procs["sim_bridge"].pid, signal.SIGCONT)
        assert status.level == DiagnosticStatus.WARN and "stale" in status.message, status
        probe.spin_until(lambda: any("trajectory done" in s.message for s in
                                     probe.history.get(topics.SIM_ARM_STATUS, [])), 60,
                         "the bridge finishing the abandoned trajectory")
        probe.spin(1.0)
        assert sent() == 1, "the executor sent something after giving up"
        moved = _object_xy(probe)
        assert np.abs(moved - obj).max() < 1e-3, (obj, moved)
        sent_at = probe.node.get_clock().now().nanoseconds * 1e-9
        status, _ = push(obj - [0.07, 0.0], obj - [0.02, 0.0])  # still serving
        assert status.level == DiagnosticStatus.OK and status.message == "done", \
            (status, _longest_joint_state_gap(probe, sent_at))
        assert g.procs["push_executor"].poll() is None


def _longest_joint_state_gap(probe, since_s: float) -> str:
    """The longest time between two joint states the bridge published one after the other since
    `since_s` (a failure's clue: a long one says the bridge stopped publishing; none, that the
    executor itself was held up)."""
    states = probe.publications(topics.JOINT_STATES)
    recent = states.stamps >= since_s
    states = type(states)(states.stamps[recent], states.sequence[recent])
    if len(states.stamps) < 2:
        return f"{len(states.stamps)} joint state(s) received since {since_s:.3f}"
    return (f"longest gap between joint states published one after the other since "
            f"{since_s:.3f}: {states.longest_gap_s():.3f} s ({states.published} published, "
            f"{states.missed} not received by the probe, the last at {states.stamps[-1]:.3f})")


@pytest.mark.graph
@pytest.mark.parametrize("interface,answer", [
    ("action", "the controller rejected the trajectory goal"),
    ("topic", "never reached the stroke")])
def test_a_trajectory_the_robot_refuses_ends_in_not_executed(tmp_path, interface, answer):
    refusing = ["-p", "fault_reject_trajectories:=true"]
    executor = ["-p", f"controller_interface:={interface}"]
    with executor_graph(tmp_path, refusing, executor) as (g, probe, push, obj):
        status, _ = push(obj - [0.07, 0.0], obj - [0.02, 0.0])
        assert status.level == DiagnosticStatus.WARN and answer in status.message, status
        probe.spin(0.5)
        if interface == "topic":
            assert any("trajectory rejected" in s.message
                       for s in probe.history.get(topics.SIM_ARM_STATUS, []))
        else:
            assert "trajectory goal rejected: fault injection" in g.log("sim_bridge")
        topic_sent = len(probe.history.get(topics.JOINT_TRAJECTORY, []))
        assert topic_sent == (1 if interface == "topic" else 0)
        assert np.abs(_object_xy(probe) - obj).max() < 1e-3


@pytest.mark.graph
def test_a_goal_the_controller_aborts_is_not_executed_with_its_error(tmp_path):
    """FollowJointTrajectory as joint_trajectory_controller serves it: a path tolerance the arm
    cannot keep (1 mrad; it tracks within ~10) aborts the goal at once, the arm holds and the
    object stays; the executor answers with the controller's error code and message."""
    strict = ["-p", "path_tolerance_rad:=0.001"]
    with executor_graph(tmp_path, [], strict) as (g, probe, push, obj):
        status, _ = push(obj - [0.07, 0.0], obj - [0.02, 0.0])
        assert status.level == DiagnosticStatus.WARN, status
        assert "not executed: the controller aborted the trajectory: PATH_TOLERANCE_VIOLATED: " \
            "right_j" in status.message and "path tolerance 0.001 rad" in status.message, status
        probe.spin(0.5)
        assert np.abs(_object_xy(probe) - obj).max() < 1e-3
        assert len(probe.history.get(topics.JOINT_TRAJECTORY, [])) == 0  # the action only


@pytest.mark.graph
@SHARED
def test_a_goal_preempted_on_the_controller_is_not_executed_and_the_next_push_is_done(
        default_executor):
    """Another command to the controller mid-push (here: a hold on its topic) preempts the goal,
    as the JTC does; the executor answers "not executed" naming it, then serves the next push."""
    from trajectory_msgs.msg import JointTrajectoryPoint

    from ocmpc_sawyer.joint_messages import duration
    from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES

    g, probe, push, _ = default_executor
    obj = _object_xy(probe)
    hold = probe.node.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                       qos.RELIABLE_QOS)

    def hold_mid_push():
        probe.spin(1.5)  # the goal runs: the arm is on its way to the start
        q = list(probe.latest[topics.JOINT_STATES].position)
        hold.publish(JointTrajectory(joint_names=list(JOINT_NAMES), points=[
            JointTrajectoryPoint(positions=q, time_from_start=duration(0.5))]))

    away = obj + [0.0, -0.12 if obj[1] > 0 else 0.12]  # a push that touches nothing
    status, _ = push(away, away + [0.04, 0.0], during=hold_mid_push)
    assert status.level == DiagnosticStatus.WARN and "INVALID_GOAL: preempted by a " \
        "trajectory on the controller's topic" in status.message, status
    probe.spin(1.0)
    status, _ = push(obj - [0.07, 0.0], obj - [0.02, 0.0])
    assert status.level == DiagnosticStatus.OK and status.message == "done", status
    assert _object_xy(probe)[0] - obj[0] > 0.005
    probe.node.destroy_publisher(hold)  # the graph is shared: leave the controller topic as found
