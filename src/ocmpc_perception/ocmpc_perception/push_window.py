"""Which camera frames the tracker may use around a push, and which one gets the prediction.

A push is announced by the planner's prediction (/ocmpc/objects/predicted, stamped like the push)
and closed by the executor's /ocmpc/push/status (`push_stamp`, `frame_stamp`). In between the
robot moves through the scene: a real arm (or the simulated Sawyer) is in the frames and objects
are sliding, so the tracker uses none of them (the paper takes the after-image once the arm has
retracted). `done`: the prediction goes to the first frame from `frame_stamp` on. `not executed`
or `rejected`: nothing (or not what was planned) moved, so the prediction is dropped and tracking
resumes from the frame the status names (or the status's arrival). No status within `timeout_s`:
tracking resumes with the prediction on the next frame, as the planner's own timeout does.
A finger that pushes between two frames (the sim bridge's) never shows a frame in the window.
No rclpy here; times are seconds.
"""

from __future__ import annotations

import numpy as np

from ocmpc_core.push_answer import PUSH_TIMEOUT_S, PendingPush, PushAnswer, Verdict, at_or_after


class PushWindow:
    def __init__(self, timeout_s: float = PUSH_TIMEOUT_S) -> None:
        self.pending = PendingPush(timeout_s)  # matches the answer to the push by its stamp
        self.predicted: np.ndarray | None = None  # (N, 3) in base
        self.resume_s: float | None = None  # frames from here on may be used (answered)
        self.keep_prediction = True

    @property
    def holding(self) -> bool:
        """A push is under way: frames are not to be used."""
        return self.pending.push_s is not None and self.resume_s is None

    def push_sent(self, push_stamp_s: float, predicted: np.ndarray, now_s: float) -> None:
        """The planner's prediction for the push stamped `push_stamp_s` (a new push replaces an
        unanswered one: the planner has given up on it)."""
        self.predicted, self.resume_s = np.asarray(predicted, dtype=np.float64), None
        early = self.pending.sent(push_stamp_s, now_s)  # its answer may have come first
        if early is not None:
            self._answered(early, now_s)

    def answered(self, answer: PushAnswer, now_s: float) -> None:
        """The executor's status: used if it answers the push whose prediction is held."""
        if self.pending.offer(answer, now_s) is Verdict.ANSWERED:
            self._answered(answer, now_s)

    def _answered(self, answer: PushAnswer, now_s: float) -> None:
        self.resume_s, self.keep_prediction = answer.observe_from(now_s), answer.executed

    def frame(self, frame_stamp_s: float, now_s: float) -> tuple[bool, np.ndarray | None]:
        """For the frame stamped `frame_stamp_s`: (use it?, the prediction to start from)."""
        if self.pending.push_s is None:
            return True, None
        if self.resume_s is None and self.pending.expired(now_s):
            self.resume_s = -np.inf  # never answered: go on, as the planner does
        if self.resume_s is None or not at_or_after(frame_stamp_s, self.resume_s):
            return False, None
        predicted = self.predicted if self.keep_prediction else None
        self.pending.clear()
        self.predicted, self.resume_s = None, None
        return True, predicted
