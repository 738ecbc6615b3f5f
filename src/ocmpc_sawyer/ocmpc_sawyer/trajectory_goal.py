"""A FollowJointTrajectory goal as ros2_control's joint_trajectory_controller treats it, in numpy
(no rclpy, no control_msgs): the result codes, the tolerances a goal carries, the check of the
joints against their path and their goal while it runs, and the waypoint velocities a client
sends so the controller's spline passes through the waypoints without a jerk.

The push executor is the client (`push_executor_node`); the sim bridge's arm serves the same
action with `GoalMonitor`, so the simulated controller accepts, aborts and succeeds on the rules
a real one applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .joint_trajectory import TimedPath
from .sawyer_kinematics import JOINT_NAMES

# control_msgs/action/FollowJointTrajectory.Result error codes (tests check they are equal)
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
CODE_NAMES = {SUCCESSFUL: "SUCCESSFUL", INVALID_GOAL: "INVALID_GOAL",
              INVALID_JOINTS: "INVALID_JOINTS", OLD_HEADER_TIMESTAMP: "OLD_HEADER_TIMESTAMP",
              PATH_TOLERANCE_VIOLATED: "PATH_TOLERANCE_VIOLATED",
              GOAL_TOLERANCE_VIOLATED: "GOAL_TOLERANCE_VIOLATED"}


@dataclass(frozen=True)
class Tolerances:
    """Per joint (JOINT_NAMES order) position tolerances in rad: along the path, at the goal;
    inf: not checked. `goal_time_s`: how long after the last point's time the joints may take
    to come within the goal tolerance (inf: no limit)."""

    path_rad: np.ndarray
    goal_rad: np.ndarray
    goal_time_s: float

    @classmethod
    def uniform(cls, path_rad: float, goal_rad: float, goal_time_s: float) -> "Tolerances":
        n = len(JOINT_NAMES)
        return cls(np.full(n, path_rad), np.full(n, goal_rad), goal_time_s)


def resolve(requested: dict[str, float], default_rad: float, names=JOINT_NAMES) -> np.ndarray:
    """A goal's per-joint tolerances as the controller reads them: a positive value is the
    tolerance, 0 (or a joint not named) the controller's default, negative: not checked.
    ValueError naming a joint that is not the arm's."""
    unknown = sorted(set(requested) - set(names))
    if unknown:
        raise ValueError(f"tolerance for unknown joint(s) {unknown}; the arm has {list(names)}")
    out = []
    for n in names:
        value = requested.get(n, 0.0)
        out.append(default_rad if value == 0.0 else (np.inf if value < 0 else value))
    return np.array(out, dtype=np.float64)


class GoalMonitor:
    """While a goal runs: given the time since it started and the joint positions, None (under
    way) or its end, (code, error string), as the joint_trajectory_controller decides it: a
    joint off its path by more than the path tolerance aborts at once; after the last point's
    time every joint must come within its goal tolerance before `goal_time_s` more has passed."""

    def __init__(self, path: TimedPath, tolerances: Tolerances, names=JOINT_NAMES) -> None:
        self.path, self.tol, self.names = path, tolerances, list(names)

    def desired(self, t: float) -> np.ndarray:
        return self.path.at(t)[0]

    def update(self, t: float, q: np.ndarray) -> tuple[int, str] | None:
        q = np.asarray(q, dtype=np.float64)
        end = float(self.path.ts[-1])
        if t < end:
            off = np.abs(q - self.desired(t))
            bad = off > self.tol.path_rad
            if bad.any():
                j = int(np.argmax(np.where(bad, off - self.tol.path_rad, -np.inf)))
                return PATH_TOLERANCE_VIOLATED, (
                    f"{self.names[j]} {off[j]:.3f} rad off its path at t = {t:.2f} s "
                    f"(path tolerance {self.tol.path_rad[j]:.3f} rad)")
            return None
        off = np.abs(q - self.path.qs[-1])
        if np.all(off <= self.tol.goal_rad):
            return SUCCESSFUL, ""
        if t - end > self.tol.goal_time_s:
            j = int(np.argmax(off - self.tol.goal_rad))
            return GOAL_TOLERANCE_VIOLATED, (
                f"{self.names[j]} still {off[j]:.3f} rad from the goal {t - end:.2f} s after the "
                f"trajectory's end (goal tolerance {self.tol.goal_rad[j]:.3f} rad, goal time "
                f"tolerance {self.tol.goal_time_s:.2f} s)")
        return None


def waypoint_velocities(times_s: np.ndarray, positions: np.ndarray, start_q: np.ndarray,
                        stops: set[int]) -> np.ndarray:
    """(W, J) velocities for the waypoints: 0 at each index in `stops` (where the path turns:
    the controller's spline must not round a corner near the table) and at the last point;
    elsewhere the mean of the two adjacent segments' velocities (a straight run at constant
    speed, as `time_path` timed it)."""
    t = np.concatenate([[0.0], np.asarray(times_s, dtype=np.float64)])
    q = np.vstack([np.asarray(start_q, dtype=np.float64)[None], positions])
    seg = np.diff(q, axis=0) / np.diff(t)[:, None]  # (W, J): segment i ends at waypoint i
    v = np.zeros_like(seg)
    v[:-1] = 0.5 * (seg[:-1] + seg[1:])
    for i in stops | {len(v) - 1}:
        v[i] = 0.0
    return v
