"""The simulated arm's FollowJointTrajectory action, served the way ros2_control's
joint_trajectory_controller serves it, so the push executor meets in simulation what it meets on
the real cell.

- A goal is rejected when it names other joints, breaks a joint limit (`check_trajectory`), has a
  header stamp whose trajectory is already over, or when `fault_reject_trajectories` is set.
- An accepted goal replaces (aborts: "preempted") the one running, as does a trajectory on the
  controller's topic.
- While it runs: feedback (desired, actual, error) every `feedback_period_s`; a joint off its path
  by more than the path tolerance aborts it with PATH_TOLERANCE_VIOLATED and the arm holds where
  it is; after the last point every joint must come within the goal tolerance before the goal
  time tolerance has passed (SUCCESSFUL, else GOAL_TOLERANCE_VIOLATED). A goal's tolerance of 0
  is the controller's default (`controller_*` parameters; 0 there: not checked, as the JTC's
  defaults), negative: not checked.
- A cancel request is accepted: the arm holds, the goal ends canceled.

The physics thread calls `tick` under the world lock; the executor's timer calls `serve`, which
publishes feedback and ends goals (rclpy goal handles belong to the executor's thread).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectoryPoint

from ocmpc_core import topics
from ocmpc_core.stamps import seconds
from ocmpc_sawyer.joint_messages import goal_tolerances, trajectory_from_msg
from ocmpc_sawyer.joint_trajectory import TrajectoryRejected, check_trajectory
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES
from ocmpc_sawyer.trajectory_goal import (
    CODE_NAMES,
    SUCCESSFUL,
    GoalMonitor,
    Tolerances,
    resolve,
)


@dataclass(frozen=True)
class ControllerDefaults:
    path_rad: float = 0.0  # 0: not checked
    goal_rad: float = 0.0
    goal_time_s: float = 0.0  # 0: no limit

    def tolerances(self, goal: FollowJointTrajectory.Goal) -> Tolerances:
        path, at_goal, goal_time = goal_tolerances(goal)
        as_limit = lambda v: v if v > 0 else np.inf  # noqa: E731
        return Tolerances(resolve(path, as_limit(self.path_rad)),
                          resolve(at_goal, as_limit(self.goal_rad)),
                          goal_time if goal_time > 0 else as_limit(self.goal_time_s))


class _Following:
    """The goal being followed: its handle, monitor, time since it began, and its end."""

    def __init__(self, handle, monitor: GoalMonitor) -> None:
        self.handle, self.monitor = handle, monitor
        self.t = 0.0
        self.q = monitor.path.qs[0].copy()
        self.end: tuple[int, str] | None = None  # (code, error string), set by tick or preempt
        self.cancelled = False
        self.done = Future()
        self.fed_at = -1.0


class SimController:
    """The action server of the simulated arm (see the module docstring)."""

    def __init__(self, node, cell, world, defaults: ControllerDefaults,
                 reject_all: Callable[[], bool], arm_counts: dict[str, int],
                 feedback_period_s: float = 0.1) -> None:
        """`arm_counts`: the arm's trajectory counts (followed, rejected), which goals add to as
        trajectories on the topic do."""
        self.node, self.cell, self.world = node, cell, world
        self.arm_counts = arm_counts
        self.defaults, self.reject_all = defaults, reject_all
        self.feedback_period_s = feedback_period_s
        self.current: _Following | None = None
        self.counts = {"goals": 0, "goals_rejected": 0, "goals_succeeded": 0,
                       "goals_aborted": 0, "goals_canceled": 0}
        self.server = ActionServer(
            node, FollowJointTrajectory, topics.FOLLOW_JOINT_TRAJECTORY, self._execute,
            goal_callback=self._check, cancel_callback=lambda _h: CancelResponse.ACCEPT)

    # ---- executor thread -----------------------------------------------------------------
    def _check(self, goal: FollowJointTrajectory.Goal) -> GoalResponse:
        try:
            why = self._refusal(goal)
        except (TrajectoryRejected, ValueError) as exc:
            why = str(exc)
        if why:
            self.counts["goals_rejected"] += 1
            self.arm_counts["rejected"] += 1
            self.node.get_logger().warning(f"trajectory goal rejected: {why}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _refusal(self, goal: FollowJointTrajectory.Goal) -> str | None:
        if self.reject_all():
            return "fault injection: every trajectory is refused"
        names, times, positions = trajectory_from_msg(goal.trajectory)
        if len(times) == 0:
            return "the trajectory has no points"
        self.defaults.tolerances(goal)  # unknown joints in the tolerances: ValueError
        stamp = seconds(goal.trajectory.header.stamp)
        now = seconds(self.node.get_clock().now().to_msg())
        if stamp > 0 and stamp + float(times[-1]) < now:
            return f"its header stamp is {now - stamp:.1f} s old: the trajectory is already over"
        with self.world:
            check_trajectory(names, times, positions, self.cell.arm.q())
        return None

    async def _execute(self, handle) -> FollowJointTrajectory.Result:
        goal = handle.request
        _, times, positions = trajectory_from_msg(goal.trajectory)
        self.preempt("preempted by a new goal")
        try:
            with self.world:
                self.cell.arm.begin(times, positions)
                path = self.cell.arm.active[0]
        except (TrajectoryRejected, ValueError) as exc:  # the arm moved since the check
            handle.abort()
            return FollowJointTrajectory.Result(
                error_code=FollowJointTrajectory.Result.INVALID_GOAL, error_string=str(exc))
        self.counts["goals"] += 1
        self.arm_counts["trajectories"] += 1
        following = _Following(handle, GoalMonitor(path, self.defaults.tolerances(goal)))
        self.current = following
        return await following.done

    def preempt(self, reason: str) -> None:
        """End the running goal (a new goal or a topic trajectory replaces it); one that has
        just ended on its own is answered with its own end."""
        f = self.current
        if f is None:
            return
        if f.end is None:
            f.end = (FollowJointTrajectory.Result.INVALID_GOAL, reason)
        self.serve()

    def serve(self) -> None:
        """Feedback for the running goal, and its end once decided (executor thread)."""
        f = self.current
        if f is None:
            return
        if f.end is None and f.handle.is_cancel_requested:
            with self.world:
                self.cell.arm.hold()
            f.end, f.cancelled = (SUCCESSFUL, "canceled"), True
        if f.end is None:
            if f.t - f.fed_at >= self.feedback_period_s:
                f.fed_at = f.t
                f.handle.publish_feedback(self._feedback(f))
            return
        code, message = f.end
        if f.cancelled:
            f.handle.canceled()
            self.counts["goals_canceled"] += 1
        elif code == SUCCESSFUL:
            f.handle.succeed()
            self.counts["goals_succeeded"] += 1
        else:
            f.handle.abort()
            self.counts["goals_aborted"] += 1
            self.node.get_logger().warning(
                f"trajectory goal aborted: {CODE_NAMES.get(code, code)}: {message}")
        f.done.set_result(FollowJointTrajectory.Result(error_code=code, error_string=message))
        self.current = None

    def _feedback(self, f: _Following) -> FollowJointTrajectory.Feedback:
        desired = f.monitor.desired(f.t)
        point = lambda q: JointTrajectoryPoint(positions=[float(v) for v in q])  # noqa: E731
        fb = FollowJointTrajectory.Feedback(joint_names=list(JOINT_NAMES), desired=point(desired),
                                            actual=point(f.q), error=point(desired - f.q))
        fb.header.stamp = self.node.get_clock().now().to_msg()
        return fb

    # ---- physics thread (under the world lock) ---------------------------------------------
    def tick(self, dt_s: float, q: np.ndarray) -> None:
        f = self.current
        if f is None or f.end is not None:
            return
        f.t += dt_s
        f.q = q
        end = f.monitor.update(f.t, q)
        if end is not None:
            if end[0] != SUCCESSFUL:
                self.cell.arm.hold()
            f.end = end
