"""trajectory_msgs/JointTrajectory, control_msgs FollowJointTrajectory goals and
sensor_msgs/JointState <-> numpy, for the arm's interfaces (the push executor sends trajectories,
the robot or the sim bridge follows them and reports joint states)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ocmpc_core.stamps import seconds  # a Duration has the same sec / nanosec as a Time


def duration(t_s: float) -> Duration:
    sec = int(np.floor(t_s))
    return Duration(sec=sec, nanosec=int(round((t_s - sec) * 1e9)) % 1_000_000_000)


def trajectory_to_msg(
    names: list[str], times_s: np.ndarray, positions: np.ndarray, header: Header,
    velocities: np.ndarray | None = None,
) -> JointTrajectory:
    points = []
    for i, (t, q) in enumerate(zip(times_s, positions)):
        point = JointTrajectoryPoint(positions=[float(v) for v in q], time_from_start=duration(t))
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[i]]
        points.append(point)
    return JointTrajectory(header=header, joint_names=list(names), points=points)


def follow_goal(trajectory: JointTrajectory, path_rad: float, goal_rad: float,
                goal_time_s: float) -> FollowJointTrajectory.Goal:
    """A FollowJointTrajectory goal for `trajectory`, every joint with the same position
    tolerances along the path and at the goal."""
    names = trajectory.joint_names
    return FollowJointTrajectory.Goal(
        trajectory=trajectory,
        path_tolerance=[JointTolerance(name=n, position=float(path_rad)) for n in names],
        goal_tolerance=[JointTolerance(name=n, position=float(goal_rad)) for n in names],
        goal_time_tolerance=duration(goal_time_s))


def goal_tolerances(goal: FollowJointTrajectory.Goal) -> tuple[dict, dict, float]:
    """(path position tolerance by joint, goal position tolerance by joint, goal time s) as the
    goal asks them (0: the controller's default, negative: not checked)."""
    return ({t.name: t.position for t in goal.path_tolerance},
            {t.name: t.position for t in goal.goal_tolerance},
            seconds(goal.goal_time_tolerance))


def trajectory_from_msg(msg: JointTrajectory) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, times (N,), positions (N, J)); ValueError naming a point without J positions."""
    names = list(msg.joint_names)
    for i, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise ValueError(f"point {i} has {len(p.positions)} positions for {len(names)} joints")
    times = np.array([seconds(p.time_from_start) for p in msg.points])
    positions = np.array([list(p.positions) for p in msg.points], dtype=np.float64)
    return names, times, positions.reshape(len(msg.points), len(names))


def joint_state_msg(names: list[str], q: np.ndarray, v: np.ndarray, header: Header) -> JointState:
    return JointState(header=header, name=list(names), position=[float(x) for x in q],
                      velocity=[float(x) for x in v])


def joint_positions(msg: JointState, names: list[str]) -> np.ndarray:
    """The positions of `names` from a JointState (any order, extra joints ignored); KeyError
    naming a missing joint."""
    index = {n: i for i, n in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise KeyError(f"joint state lacks {missing}")
    return np.array([msg.position[index[n]] for n in names], dtype=np.float64)
