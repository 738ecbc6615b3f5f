"""Joint trajectories as a JointTrajectoryController takes them: timing a joint path from the
Sawyer's velocity limits, and the checks a controller applies before it moves anything.

Pure numpy (the push executor turns the result into trajectory_msgs/JointTrajectory; the sim
bridge checks the same rules on what it receives, as the real controller would).
"""

from __future__ import annotations

import numpy as np

from .sawyer_kinematics import JOINT_NAMES, LOWER, UPPER, VELOCITY_LIMITS


class TrajectoryRejected(ValueError):
    """A trajectory that breaks a joint's position or velocity limit, or is malformed."""


def time_path(
    q_path: np.ndarray, speed_ratio: float = 0.3, min_segment_s: float = 0.02
) -> np.ndarray:
    """(W,) times from start for the joint waypoints (W, 7): each segment as long as its slowest
    joint needs at `speed_ratio` of its velocity limit (Intera's default ratio: 0.3)."""
    if not 0.0 < speed_ratio <= 1.0:
        raise ValueError(f"speed_ratio must be in (0, 1], got {speed_ratio}")
    q = np.asarray(q_path, dtype=np.float64)
    steps = np.abs(np.diff(q, axis=0)) / (speed_ratio * VELOCITY_LIMITS)
    durations = np.maximum(steps.max(axis=1, initial=0.0), min_segment_s)
    return np.concatenate([[0.0], np.cumsum(durations)])


def check_trajectory(
    names: list[str], times_s: np.ndarray, positions: np.ndarray, start_q: np.ndarray,
    velocity_margin: float = 1.01,
) -> None:
    """Raise TrajectoryRejected unless the trajectory moves exactly right_j0..right_j6, within
    their ranges, with increasing times and no joint faster than its limit (from `start_q` to the
    first point over the first point's time, then point to point)."""
    if list(names) != list(JOINT_NAMES):
        raise TrajectoryRejected(f"joint names must be {list(JOINT_NAMES)}, got {list(names)}")
    t = np.asarray(times_s, dtype=np.float64)
    q = np.asarray(positions, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(JOINT_NAMES) or len(t) != len(q) or len(q) == 0:
        raise TrajectoryRejected(f"expected N points of 7 positions with N times, got {q.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        raise TrajectoryRejected("positions and times must be finite")
    if t[0] <= 0 or np.any(np.diff(t) <= 0):
        raise TrajectoryRejected("time_from_start must be positive and strictly increasing")
    low, high = q < LOWER - 1e-9, q > UPPER + 1e-9
    if low.any() or high.any():
        i, j = np.argwhere(low | high)[0]
        raise TrajectoryRejected(
            f"point {i}: {JOINT_NAMES[j]} = {q[i, j]:.3f} rad is outside "
            f"[{LOWER[j]}, {UPPER[j]}]"
        )
    path = np.vstack([np.asarray(start_q, dtype=np.float64)[None], q])
    speed = np.abs(np.diff(path, axis=0)) / np.diff(np.concatenate([[0.0], t]))[:, None]
    over = speed > velocity_margin * VELOCITY_LIMITS
    if over.any():
        i, j = np.argwhere(over)[0]
        raise TrajectoryRejected(
            f"segment to point {i}: {JOINT_NAMES[j]} at {speed[i, j]:.2f} rad/s exceeds its "
            f"{VELOCITY_LIMITS[j]} rad/s limit"
        )


class TimedPath:
    """A joint trajectory from `start_q` at 0 through `positions` at `times_s`, prepared once: a
    simulated controller samples it every physics step (500 times a simulated second)."""

    def __init__(self, times_s: np.ndarray, positions: np.ndarray, start_q: np.ndarray) -> None:
        self.ts = np.concatenate([[0.0], np.asarray(times_s, dtype=np.float64)])
        self.qs = np.vstack([np.asarray(start_q, dtype=np.float64)[None], positions])
        self.velocities = np.diff(self.qs, axis=0) / np.diff(self.ts)[:, None]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The joint target and velocity at time t (linear between points; at rest before 0 and
        after the last point)."""
        if t <= 0.0 or t >= self.ts[-1]:
            return (self.qs[0] if t <= 0.0 else self.qs[-1]).copy(), np.zeros(self.qs.shape[1])
        i = int(np.searchsorted(self.ts, t, side="right")) - 1
        v = self.velocities[i]
        return self.qs[i] + v * (t - self.ts[i]), v.copy()


def sample(
    times_s: np.ndarray, positions: np.ndarray, start_q: np.ndarray, t: float
) -> tuple[np.ndarray, np.ndarray]:
    """The trajectory's joint target and velocity at time t (`TimedPath.at`, for one sample)."""
    return TimedPath(times_s, positions, start_q).at(t)
