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

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass
class _Pending:
    push_stamp_s: float
    predicted: np.ndarray  # (N, 3) in base
    received_s: float
    resume_s: float | None = None  # frames from here on may be used (the push was answered)
    keep_prediction: bool = True


class PushWindow:
    def __init__(self, timeout_s: float = 30.0) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        self.timeout_s = timeout_s
        self.pending: _Pending | None = None
        # answers that came before their prediction (two topics, no order between them)
        self._early: deque[tuple[float, bool, float | None]] = deque(maxlen=5)

    @property
    def holding(self) -> bool:
        """A push is under way: frames are not to be used."""
        return self.pending is not None and self.pending.resume_s is None

    def push_sent(self, push_stamp_s: float, predicted: np.ndarray, now_s: float) -> None:
        """The planner's prediction for the push stamped `push_stamp_s` (a new push replaces an
        unanswered one: the planner has given up on it)."""
        self.pending = _Pending(push_stamp_s, np.asarray(predicted, dtype=np.float64), now_s)
        for stamp, executed, frame_s in list(self._early):
            if abs(stamp - push_stamp_s) < 1e-6:
                self._early.remove((stamp, executed, frame_s))
                self.answered(stamp, executed, frame_s, now_s)

    def answered(self, push_stamp_s: float, executed: bool, frame_stamp_s: float | None,
                 now_s: float) -> None:
        """The executor's status for the push stamped `push_stamp_s`: `executed` for `done`."""
        p = self.pending
        if p is None or abs(p.push_stamp_s - push_stamp_s) > 1e-6:
            self._early.append((push_stamp_s, executed, frame_stamp_s))
            return
        p.resume_s = frame_stamp_s if frame_stamp_s is not None else now_s
        p.keep_prediction = executed

    def frame(self, frame_stamp_s: float, now_s: float) -> tuple[bool, np.ndarray | None]:
        """For the frame stamped `frame_stamp_s`: (use it?, the prediction to start from)."""
        p = self.pending
        if p is None:
            return True, None
        if p.resume_s is None and now_s - p.received_s > self.timeout_s:
            p.resume_s = -np.inf  # never answered: go on, as the planner does
        if p.resume_s is None or frame_stamp_s + 1e-6 < p.resume_s:
            return False, None
        self.pending = None
        return True, (p.predicted if p.keep_prediction else None)
