"""The push executor's core (no rclpy): a push -> a timed joint trajectory -> the controller's
result (FollowJointTrajectory) or, for a controller offering only its topic, watching the joint
states until the arm is parked again -> done, or a clear reason why not.

The node (`push_executor_node`) feeds it messages and the clock; everything it decides is here so
it is tested without ROS: the push envelope first (nothing else refuses so early), then IK for the
whole path (an unreachable waypoint moves nothing), then the start against the latest depth frame
(a finger landing on an object moves nothing), then arrival within `arrival_tolerance_rad` of
the park pose before `expected duration + timeout_margin_s`, with the joint states never older
than `stale_s`. With the action the controller's result decides, and the joint states cross-check
it (a result of success with the arm elsewhere is not done).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_envelope import PushEnvelope

from .finger_ik import FingerIK
from .joint_trajectory import time_path
from .push_path import PushPathConfig, solve_path, tip_path
from .start_check import StartCheckConfig, check_start
from .trajectory_goal import CODE_NAMES, SUCCESSFUL, waypoint_velocities

PARK_TIP = (0.25, -0.5, 0.3)  # finger tip behind and above the table, out of the camera's view
# a push is done only if the joint states were seen this close to the stroke's start (a refused
# trajectory leaves the arm parked, and parked is where a push ends too)
STROKE_SEEN_RAD = 0.05


@dataclass(frozen=True)
class ExecutorConfig:
    speed_ratio: float = 0.3  # share of each joint's velocity limit (Intera's default)
    arrival_tolerance_rad: float = 0.01  # the goal tolerance too
    # how far a joint may stray from its path (the action's path tolerance): the simulated arm
    # tracks within 0.01 rad at speed_ratio 0.3
    path_tolerance_rad: float = 0.05
    timeout_margin_s: float = 5.0
    stale_s: float = 0.5
    path: PushPathConfig = field(default_factory=PushPathConfig)
    # None: no start check (no depth camera); else a push needs a depth frame to start
    start_check: StartCheckConfig | None = field(default_factory=StartCheckConfig)


class StaleWatch:
    """Whether a watch tick may judge the joint states: only at the second tick in a row that finds
    them older than `stale_s` with nothing received between. rclpy's single-threaded executor runs
    the timers that are due before the subscriptions that are ready in the same wait, so a node
    that was itself held up (a loaded machine, a slow callback) first sees the last message's age
    while newer ones wait behind its timer: "stale" would be the node's own delay, not the
    driver's. A driver that really stopped is called stale one tick later."""

    def __init__(self) -> None:
        self._stale_before = False  # the tick before found the joint states stale
        self._seen_at: float | None = None  # the receipt time of the state that tick saw
        self.stale = False  # the last tick judged them stale (what diagnostics report)

    def may_judge(self, age_s: float, stale_s: float, received_at: float | None) -> bool:
        """`age_s` of the latest joint state, received (monotonic) at `received_at`."""
        if age_s <= stale_s:
            self._stale_before = self.stale = False
            return True
        if self._stale_before and self._seen_at == received_at:
            self.stale = True
            return True  # stale at the tick before too, and nothing arrived since
        self._stale_before, self._seen_at = True, received_at
        return False


def park_pose(ik: FingerIK) -> np.ndarray:
    """The joint positions of the park pose (PARK_TIP, finger down)."""
    park = ik.solve(np.array(PARK_TIP))
    if not park.reached:
        raise RuntimeError(f"the park pose {PARK_TIP} is out of reach")
    return park.q


def push_motion(ik: FingerIK, start_xy, end_xy, q_now: np.ndarray, park_q: np.ndarray,
                table_z: float, path: PushPathConfig, speed_ratio: float
                ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """One push as joint motion from q_now: (times (W,), positions (W, 7) ending at park_q, the
    indices of the stroke's first and last points). Raises Unreachable (nothing to send)."""
    tips = tip_path(start_xy, end_xy, table_z, path)
    q_path = np.vstack([solve_path(ik, tips, seed=q_now), park_q[None]])
    times = time_path(np.vstack([q_now[None], q_path]), speed_ratio)[1:]
    low = np.flatnonzero(np.isclose(tips[:, 2], table_z + path.contact_height_m))
    return times, q_path, (int(low[0]), int(low[-1]))


def motion_velocities(motion: "Motion", q_start: np.ndarray) -> np.ndarray:
    """The waypoint velocities sent with a push's trajectory: at rest where the path turns (above
    the start, at the start, at the end, above the end, parked), constant along each straight
    run, so a controller's spline through the points does not round a corner at the table."""
    first, last = motion.stroke, motion.stroke_end
    return waypoint_velocities(motion.times, motion.positions, q_start,
                               {0, first, last, len(motion.times) - 2})


class NotStarted(ValueError):
    """The push was not started; nothing was sent to the arm."""


@dataclass
class Motion:
    times: np.ndarray  # (W,) s from the send
    positions: np.ndarray  # (W, 7)
    sent_s: float
    stroke: int = 0  # index of the stroke's first point: the arm must be seen there
    stroke_end: int = 0  # index of its last point
    stroke_seen: bool = False
    by_result: bool = False  # the controller's action result decides "done", not the watch

    @property
    def target(self) -> np.ndarray:
        return self.positions[-1]


class PushExecution:
    def __init__(self, envelope: PushEnvelope, table_z: float,
                 config: ExecutorConfig | None = None, ik: FingerIK | None = None) -> None:
        self.envelope, self.table_z = envelope, table_z
        self.config = config or ExecutorConfig()
        self.ik = ik or FingerIK()
        self.park_q = park_pose(self.ik)
        self.motion: Motion | None = None

    def start(self, start_xy, end_xy, q_now: np.ndarray | None, state_age_s: float,
              now_s: float,
              depth: Callable[[], tuple[np.ndarray, CameraModel]] | None = None,
              by_result: bool = False) -> Motion:
        """The trajectory for one push from the current joint positions (sent by the caller);
        `depth()`: the latest depth frame (metres) and its camera, taken with the arm parked
        (called only once the envelope and the joint state passed; it raises NotStarted when
        there is none).
        `by_result`: the controller's action result ends it (`finish`), the watch only fails it.
        Raises PushRejected (envelope), NotStarted (busy, no fresh joint state or depth frame),
        StartOnObject / StartUnknown (the depth frame) or Unreachable."""
        c = self.config
        start, end = self.envelope.check(start_xy, end_xy)
        if self.motion is not None:
            raise NotStarted("a push is still being executed")
        if q_now is None or state_age_s > c.stale_s:
            age = "none received" if q_now is None else f"the latest is {state_age_s:.2f} s old"
            raise NotStarted(f"no fresh joint state ({age}; limit {c.stale_s} s)")
        frame = None
        if c.start_check is not None:
            if depth is None:
                raise NotStarted("no fresh depth frame to check the push start against")
            frame = depth()
        times, q_path, (stroke, stroke_end) = push_motion(
            self.ik, start, end, q_now, self.park_q, self.table_z, c.path, c.speed_ratio)
        if frame is not None:
            check_start(frame[0], frame[1], self.table_z, start, c.start_check)
        self.motion = Motion(times, q_path, now_s, stroke, stroke_end, by_result=by_result)
        return self.motion

    def abandon(self) -> None:
        """The controller refused the goal: nothing runs."""
        self.motion = None

    def finish(self, code: int, error: str, q_now: np.ndarray | None) -> str:
        """The controller's result for the running push: "done", or why it is not, its error
        code named; a success with the joints away from the park pose (or never seen at the
        stroke) is not done either: the joint states cross-check the controller."""
        m, c = self.motion, self.config
        self.motion = None
        if m is None:
            return "no push was running"
        if code != SUCCESSFUL:
            return f"the controller aborted the trajectory: {CODE_NAMES.get(code, code)}" + (
                f": {error}" if error else "")
        if q_now is None:
            return "the controller reported success, but no joint state confirms it"
        worst = float(np.abs(q_now - m.target).max())
        if worst > c.arrival_tolerance_rad or not m.stroke_seen:
            return (f"the controller reported success, but the joint states say otherwise (a "
                    f"joint {worst:.3f} rad from the park pose"
                    f"{'' if m.stroke_seen else ', the stroke never seen'})")
        return "done"

    def check(self, q_now: np.ndarray | None, state_age_s: float, now_s: float) -> str | None:
        """While a push runs: None (under way), "done" (parked), or the reason it failed (the
        motion is then abandoned: nothing further is sent)."""
        m, c = self.motion, self.config
        if m is None:
            return None
        outcome = None
        if q_now is not None and np.abs(q_now - m.positions[m.stroke]).max() < STROKE_SEEN_RAD:
            m.stroke_seen = True  # evidence that the trajectory was followed, not just parked
        if q_now is None or state_age_s > c.stale_s:
            outcome = f"joint states stale for {state_age_s:.2f} s (limit {c.stale_s} s)"
        elif m.by_result:  # the controller's result decides; the watch only gives up
            if now_s - m.sent_s <= m.times[-1] + c.timeout_margin_s:
                return None
            outcome = (f"no result from the controller within "
                       f"{m.times[-1] + c.timeout_margin_s:.1f} s")
        elif m.stroke_seen and np.abs(q_now - m.target).max() < c.arrival_tolerance_rad and \
                now_s - m.sent_s >= m.times[-1]:
            outcome = "done"
        elif now_s - m.sent_s > m.times[-1] + c.timeout_margin_s:
            worst = float(np.abs(q_now - m.target).max())
            outcome = (f"the arm did not arrive within {m.times[-1] + c.timeout_margin_s:.1f} s "
                       f"(a joint {worst:.3f} rad from the park pose)" if m.stroke_seen else
                       "the arm never reached the stroke (was the trajectory refused?)")
        if outcome is not None:
            self.motion = None
        return outcome
