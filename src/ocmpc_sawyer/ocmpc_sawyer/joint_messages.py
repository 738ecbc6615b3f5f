"""trajectory_msgs/JointTrajectory and sensor_msgs/JointState <-> numpy, for the arm's two topics
(the push executor sends trajectories, the robot or the sim bridge reports joint states)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def trajectory_to_msg(
    names: list[str], times_s: np.ndarray, positions: np.ndarray, header: Header
) -> JointTrajectory:
    points = []
    for t, q in zip(times_s, positions):
        sec = int(np.floor(t))
        points.append(JointTrajectoryPoint(
            positions=[float(v) for v in q],
            time_from_start=Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000),
        ))
    return JointTrajectory(header=header, joint_names=list(names), points=points)


def trajectory_from_msg(msg: JointTrajectory) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, times (N,), positions (N, J)); ValueError naming a point without J positions."""
    names = list(msg.joint_names)
    for i, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise ValueError(f"point {i} has {len(p.positions)} positions for {len(names)} joints")
    times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                      for p in msg.points])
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
