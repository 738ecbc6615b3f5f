"""FollowJointTrajectory rules in numpy: result codes as control_msgs has them, tolerances as
joint_trajectory_controller reads them, the monitor's decisions, the sent velocities."""

import numpy as np
import pytest
from control_msgs.action import FollowJointTrajectory
from std_msgs.msg import Header

from ocmpc_sawyer import trajectory_goal as tg
from ocmpc_sawyer.joint_messages import follow_goal, goal_tolerances, trajectory_to_msg
from ocmpc_sawyer.joint_trajectory import TimedPath
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES


def test_the_codes_are_control_msgs_own():
    R = FollowJointTrajectory.Result
    for name, code in [("SUCCESSFUL", tg.SUCCESSFUL), ("INVALID_GOAL", tg.INVALID_GOAL),
                       ("INVALID_JOINTS", tg.INVALID_JOINTS),
                       ("OLD_HEADER_TIMESTAMP", tg.OLD_HEADER_TIMESTAMP),
                       ("PATH_TOLERANCE_VIOLATED", tg.PATH_TOLERANCE_VIOLATED),
                       ("GOAL_TOLERANCE_VIOLATED", tg.GOAL_TOLERANCE_VIOLATED)]:
        assert getattr(R, name) == code and tg.CODE_NAMES[code] == name


def test_tolerances_resolve_as_the_controller_reads_them():
    got = tg.resolve({"right_j0": 0.1, "right_j1": 0.0, "right_j2": -1.0}, 0.05)
    assert got[0] == 0.1 and got[1] == 0.05 and np.isinf(got[2]) and got[3] == 0.05
    with pytest.raises(ValueError, match="unknown joint.*'head_pan'"):
        tg.resolve({"head_pan": 0.1}, 0.05)


def test_a_goal_message_carries_the_tolerances_back():
    times = np.array([1.0, 2.0])
    q = np.zeros((2, 7))
    goal = follow_goal(trajectory_to_msg(list(JOINT_NAMES), times, q, Header()), 0.05, 0.01, 2.0)
    path, at_goal, goal_time = goal_tolerances(goal)
    assert path == dict.fromkeys(JOINT_NAMES, 0.05)
    assert at_goal == dict.fromkeys(JOINT_NAMES, 0.01) and goal_time == 2.0
    assert goal.trajectory.header.stamp.sec == 0  # "start now"


def _monitor(path_rad=0.05, goal_rad=0.01, goal_time_s=1.0):
    start = np.zeros(7)
    path = TimedPath(np.array([1.0, 2.0]), np.array([[0.2] * 7, [0.4] * 7]), start)
    return tg.GoalMonitor(path, tg.Tolerances.uniform(path_rad, goal_rad, goal_time_s)), path


def test_on_its_path_a_goal_runs_and_ends_successful_once_at_the_goal():
    monitor, path = _monitor()
    assert monitor.update(0.5, path.at(0.5)[0] + 0.04) is None  # within the path tolerance
    assert monitor.update(2.0, np.full(7, 0.39)) is None  # at the end, not yet at the goal
    assert monitor.update(2.5, np.full(7, 0.395)) == (tg.SUCCESSFUL, "")


def test_off_its_path_or_late_at_the_goal_a_goal_aborts_naming_the_joint():
    monitor, path = _monitor()
    q = path.at(1.5)[0]
    q[3] += 0.08
    code, message = monitor.update(1.5, q)
    assert code == tg.PATH_TOLERANCE_VIOLATED and "right_j3 0.080 rad off its path" in message
    code, message = monitor.update(3.2, np.full(7, 0.3))
    assert code == tg.GOAL_TOLERANCE_VIOLATED and "0.100 rad from the goal" in message
    unchecked, _ = _monitor(path_rad=np.inf, goal_time_s=np.inf)
    assert unchecked.update(1.5, q + 1.0) is None and unchecked.update(99.0, q) is None


def test_velocities_are_zero_at_stops_and_the_segment_mean_between():
    times = np.array([1.0, 2.0, 3.0, 4.0])
    q = np.array([[1.0], [2.0], [3.0], [3.0]])
    v = tg.waypoint_velocities(times, q, np.array([0.0]), stops={2})
    np.testing.assert_allclose(v[:, 0], [1.0, 1.0, 0.0, 0.0])
