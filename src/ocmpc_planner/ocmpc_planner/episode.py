"""One closed-loop pushing episode as a ROS-free state machine: plan -> push -> observe -> done /
failed.

The planner node and the in-process benchmark both drive a `PushEpisode`; the decisions live here
once: when the episode is done (the controller's own estimate, never the simulator's truth), when
the push budget is spent, how many non-finite plans in a row end it, which frame may be observed
after a push (one taken after the executor answered, or after the push if no answer came in time).
Times are plain seconds given by the caller (message stamps in the node, none in the benchmark).

    planning --plan()--> executing --push_answered() / timed_out()--> observing --observe()-->
    planning
        |                                                                             |
        +--(non-finite plan: step skipped)--> observing                done / failed <+
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ocmpc_core.push_answer import PUSH_TIMEOUT_S, PendingPush, PushAnswer, Verdict, at_or_after

PLANNING, EXECUTING, OBSERVING, DONE, FAILED = (
    "planning",
    "executing",
    "observing",
    "done",
    "failed",
)
OK, WARN, ERROR = "ok", "warn", "error"


class PushController(Protocol):
    """What the episode drives: ObjectCentricMPC, GreedyPushPlanner, ImplicitMPC. Optional:
    `widened` (bool), whether the last plan used a wider search (ObjectCentricMPC's stalls)."""

    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> None: ...

    def plan(self) -> tuple[np.ndarray, np.ndarray | None, object]: ...

    def observe(
        self,
        rgb: np.ndarray,
        predicted_px: np.ndarray | None,
        detections_px: np.ndarray | None = None,
    ) -> object: ...

    def set_observation(self, rgb: np.ndarray, centres_px: np.ndarray) -> None: ...

    def estimated_distances_m(self) -> np.ndarray | None: ...

    def estimated_xy_m(self) -> np.ndarray | None: ...

    def pixels_to_metres(self, pixels: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class EpisodeConfig:
    # done when the estimate has every object this close to its goal: 1 cm, half the task's 2 cm,
    # so that perception error (calibration, resampling) does not end an episode short of it;
    # the benchmark's stop radius
    success_m: float = 0.01
    max_steps: int = 60  # push budget
    max_plan_failures: int = 5  # non-finite plans in a row before the episode ends as failed
    push_timeout_s: float = PUSH_TIMEOUT_S  # no answer from the executor within this: observe
    # the estimate says done but a detection disagrees by more than success_m: "keep_planning"
    # (default) or "reinitialise" (take the detections as the estimate, then judge again)
    on_disagreement: str = "keep_planning"
    # done only on a frame whose detections were checked against the estimate (the node: yes)
    done_needs_detections: bool = False
    # the objects whose goals decide "done" (indices in the goal's order; empty: all); the others
    # are tools that may end anywhere (`indirect`: A pushed to move B)
    goal_objects: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if (
            self.success_m < 0
            or self.max_steps < 1
            or self.max_plan_failures < 1
            or not self.push_timeout_s > 0
        ):
            raise ValueError(f"invalid episode config {self}")
        if self.on_disagreement not in ("keep_planning", "reinitialise"):
            raise ValueError("on_disagreement must be 'keep_planning' or 'reinitialise', "
                             f"got {self.on_disagreement!r}")


@dataclass(frozen=True)
class Report:
    """What the episode has to say after an event; the node publishes it as a status."""

    state: str  # running / planning (a skipped step) / done / failed
    level: str  # ok / warn / error
    message: str
    step: int  # pushes sent so far
    distances_m: np.ndarray | None = None  # the estimate's per-object distance to the goal
    disagreement_m: np.ndarray | None = None  # per object: detection vs estimate (NaN: unseen)
    reinitialised: bool = False  # the estimate was replaced by the detections


@dataclass(frozen=True)
class PlannedPush:
    push: np.ndarray  # (2, 2) metres [start, end], finite, inside the envelope
    predicted_px: (
        np.ndarray | None
    )  # the model's centres after it (None: a model without locations)
    record: object  # the planner's record (CEMResult) or None
    plan_ms: float = 0.0  # wall time of the controller's plan()


class PushEpisode:
    def __init__(self, controller: PushController, config: EpisodeConfig | None = None) -> None:
        self.controller = controller
        self.config = config or EpisodeConfig()
        self.phase: str | None = None  # None until start
        self.step = 0
        self.plan_failures = 0
        self.mean_distances_m: list[float] = []  # after the start and after every observation
        self.pending = PendingPush(self.config.push_timeout_s)  # the push sent last, its answer
        self.observe_after_s: float | None = None

    @property
    def finished(self) -> bool:
        return self.phase in (DONE, FAILED)

    # ---- events --------------------------------------------------------------------------------
    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> Report:
        """The known locations now and in the goal (same object order); refuses a mismatched
        goal.
        """
        centres_px, goal_px = np.asarray(centres_px, float), np.asarray(goal_px, float)
        if centres_px.shape != goal_px.shape or not (
            np.isfinite(centres_px).all() and np.isfinite(goal_px).all()
        ):
            self.phase = FAILED
            return Report(
                FAILED,
                ERROR,
                f"goal has {len(goal_px)} object(s), the scene {len(centres_px)}; not starting",
                0,
            )
        try:
            if any(not 0 <= k < len(goal_px) for k in self.config.goal_objects):
                raise ValueError(f"goal_objects {self.config.goal_objects} out of range for a "
                                 f"goal of {len(goal_px)} object(s)")
            self.controller.start(rgb, centres_px, goal_rgb, goal_px)
        except ValueError as exc:  # e.g. keep_out naming an object the goal does not have
            self.phase = FAILED
            return Report(FAILED, ERROR, f"{exc}; not starting", 0)
        return self._judge()

    def plan(self, now_s: float = 0.0) -> PlannedPush | Report:
        """The next push to send (phase -> executing), or a Report: a skipped step or the end."""
        if self.phase != PLANNING:
            raise RuntimeError(
                f"plan() in phase {self.phase!r}; the episode plans only in {PLANNING!r}"
            )
        t0 = time.perf_counter()
        try:
            push, predicted_px, record = self.controller.plan()
            finite = bool(
                np.isfinite(push).all()
                and (predicted_px is None or np.isfinite(predicted_px).all())
            )
            reason = "plan or prediction not finite"
        except RuntimeError as exc:  # CEM: every sampled sequence had a non-finite cost
            finite, reason = False, str(exc)
        if not finite:
            self.plan_failures += 1
            if self.plan_failures >= self.config.max_plan_failures:
                self.phase = FAILED
                return Report(
                    FAILED,
                    ERROR,
                    f"model output not finite in {self.plan_failures} plans in a row "
                    f"({reason}); nothing published, episode ended",
                    self.step,
                )
            self.phase, self.observe_after_s = OBSERVING, now_s
            return Report(
                PLANNING,
                ERROR,
                f"{reason}; step skipped, nothing published, replanning from the "
                f"next estimate ({self.plan_failures}/{self.config.max_plan_failures})",
                self.step,
            )
        self.plan_failures = 0
        self.step += 1
        self.phase = EXECUTING
        self.pending.clear()
        plan_ms = 1000 * (time.perf_counter() - t0)
        return PlannedPush(np.asarray(push, float), predicted_px, record, plan_ms)

    def push_sent(self, push_stamp_s: float, now_s: float) -> None:
        """The planned push went out stamped `push_stamp_s` at `now_s`: from now on only an answer
        naming it (or naming none) ends it, or `push_timeout_s` without one."""
        early = self.pending.sent(push_stamp_s, now_s)
        if early is not None:
            self._answered(early, now_s)

    @property
    def last_push_s(self) -> float | None:
        """The stamp of the push sent last (None before the first)."""
        return self.pending.push_s

    def push_answered(self, answer: PushAnswer, now_s: float) -> Verdict:
        """The executor answered (done, not executed or rejected): if it is the answer to the
        push in flight, observe the first frame from its `frame_stamp` on (now, if it named
        none); a late answer to a push that timed out, a duplicate or another executor's leaves
        the push in flight waiting."""
        if self.phase != EXECUTING:
            return Verdict.IGNORED
        verdict = self.pending.offer(answer, now_s)
        if verdict is Verdict.ANSWERED:
            self._answered(answer, now_s)
        return verdict

    def _answered(self, answer: PushAnswer, now_s: float) -> None:
        self.phase, self.observe_after_s = OBSERVING, answer.observe_from(now_s)

    def timed_out(self, now_s: float) -> bool:
        """No answer within the timeout: observe any frame taken after the push was sent."""
        if self.phase != EXECUTING or not self.pending.expired(now_s):
            return False
        return self.give_up_push()

    def give_up_push(self) -> bool:
        """No answer will come (the executor left with the push in flight): observe any frame
        taken after the push was sent, as on a timeout; False when no push is in flight."""
        if self.phase != EXECUTING:
            return False
        self.phase, self.observe_after_s = OBSERVING, self.pending.sent_s
        return True

    def wants(self, stamp_s: float) -> bool:
        """Whether an estimate of the frame stamped `stamp_s` is the one to observe now."""
        return self.phase == OBSERVING and at_or_after(stamp_s, self.observe_after_s or 0.0)

    def observe(self, rgb: np.ndarray, predicted_px: np.ndarray | None,
                detections_px: np.ndarray | None = None, check: bool = False) -> Report:
        """The image after the push, through the controller's own tracker (which may snap to the
        detections); with `check`, the detections also veto a `done` they contradict."""
        self._expect_observation()
        self.controller.observe(rgb, predicted_px, detections_px)
        return self._judge(rgb, detections_px if check else None)

    def set_observation(self, rgb: np.ndarray, centres_px: np.ndarray,
                        detections_px: np.ndarray | None = None) -> Report:
        """The image after the push with an estimate from outside (the tracker node, an oracle);
        `detections_px` (segmentation, NaN rows = unseen) can veto a `done` they contradict."""
        self._expect_observation()
        self.controller.set_observation(rgb, centres_px)
        return self._judge(rgb, detections_px)

    # ---- decisions -----------------------------------------------------------------------------
    def _expect_observation(self) -> None:
        if self.phase not in (OBSERVING, EXECUTING):
            raise RuntimeError(f"observation in phase {self.phase!r}; expected one after a push")

    def _disagreement_m(self, detections_px: np.ndarray | None) -> np.ndarray | None:
        """Per object: how far its detection is from its estimate (NaN where it was not seen)."""
        if detections_px is None:
            return None
        estimate = self.controller.estimated_xy_m()
        if estimate is None:
            return None
        det = np.asarray(detections_px, dtype=np.float64).reshape(-1, 2)
        if len(det) != len(estimate):
            return None
        out = np.full(len(det), np.nan)
        seen = np.isfinite(det).all(1)
        if seen.any():
            xy = self.controller.pixels_to_metres(det[seen])
            out[seen] = np.linalg.norm(xy - estimate[seen], axis=1)
        return out

    def _judge(self, rgb: np.ndarray | None = None,
               detections_px: np.ndarray | None = None) -> Report:
        distances = self.controller.estimated_distances_m()
        c = self.config
        d = None if distances is None else np.asarray(distances, float)
        if d is not None and c.goal_objects:
            d = d[list(c.goal_objects)]
        gap = self._disagreement_m(detections_px)
        if d is not None and float(d.max()) < c.success_m and gap is not None \
                and np.nanmax(gap, initial=0.0) > c.success_m:
            k = int(np.nanargmax(gap))
            why = (f"the estimate has every object within {c.success_m} m of its goal, but object "
                   f"{k}'s detection is {gap[k]:.3f} m from its estimate")
            det = np.asarray(detections_px, float).reshape(-1, 2)
            if c.on_disagreement == "reinitialise" and rgb is not None and np.isfinite(det).all():
                self.controller.set_observation(rgb, det)
                again = self._judge()
                return Report(again.state, WARN, f"{why}; re-initialised from the detections "
                              f"({again.message})", again.step, again.distances_m, gap, True)
            self.mean_distances_m.append(float(d.mean()))
            if self.step >= c.max_steps:
                self.phase = FAILED
                return Report(FAILED, WARN, f"{why}; push budget of {c.max_steps} used", self.step,
                              d, gap)
            self.phase = PLANNING
            return Report("running", WARN, f"{why}; not done, replanning", self.step, d, gap)
        if d is not None:
            self.mean_distances_m.append(float(d.mean()))
        arrived = d is not None and float(d.max()) < c.success_m
        if arrived and gap is None and c.done_needs_detections:
            self.phase, self.observe_after_s = OBSERVING, None  # the next frame, with detections
            return Report("running", OK, f"the estimate has every object within {c.success_m} m "
                          "of its goal; waiting for a frame with detections to confirm",
                          self.step, d)
        if arrived:
            self.phase = DONE
            return Report(DONE, OK, f"every object within {c.success_m} m of its goal", self.step,
                          d, gap)
        if self.step >= c.max_steps:
            self.phase = FAILED
            return Report(FAILED, WARN, f"push budget of {c.max_steps} used", self.step, d, gap)
        self.phase = PLANNING
        wider = "; no progress lately: the last plan searched wider" if getattr(
            self.controller, "widened", False) else ""
        return Report("running", OK, f"step {self.step}{wider}", self.step, d, gap)
