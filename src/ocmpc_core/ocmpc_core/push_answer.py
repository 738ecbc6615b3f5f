"""The push contract's answer side, in one place: what an executor says on /ocmpc/push/status,
which push it answers, and which frames show the world after it.

A push is a PoseArray [start, end] on /ocmpc/push; its executor answers with a DiagnosticStatus:
OK `done`, WARN `not executed` (nothing or not what was planned moved), ERROR `rejected`, with the
values `push_stamp` (the header stamp of the push it answers) and `frame_stamp` (the first camera
frame taken after the arm parked). `answer_values` writes those values (executors), `PushAnswer`
reads a status once (everyone else), and `PendingPush` is one push in flight: it takes only the
answer naming it, holds an answer that arrived before its push was registered (two topics, no
order between them), ignores late, duplicate and foreign ones, and expires after `timeout_s`.
What a node does on expiry (observe anyway, drop the video, go on) stays the node's.

Stamps are float seconds here, compared through `same_stamp` / `at_or_after`: a ROS stamp in
float seconds resolves ~0.25 us today, two pushes or frames are never within 1 us. Message types
only (builtin_interfaces, diagnostic_msgs); no rclpy.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

PUSH_STAMP = "push_stamp"  # the stamp of the /ocmpc/push message the status answers
FRAME_STAMP = "frame_stamp"  # the stamp of the first camera frame taken after the push
PUSH_TIMEOUT_S = 30.0  # the default wait for an answer, for every node that waits
STAMP_TOLERANCE_S = 1e-6


def same_stamp(a_s: float, b_s: float) -> bool:
    """Two stamps (float seconds) are the same stamp."""
    return abs(a_s - b_s) < STAMP_TOLERANCE_S


def at_or_after(stamp_s: float, bound_s: float) -> bool:
    """`stamp_s` is `bound_s` or later (a frame that may be used after a push)."""
    return stamp_s + STAMP_TOLERANCE_S >= bound_s


def answer_values(push_stamp: Time, frame_stamp: Time | None) -> list[KeyValue]:
    """The status values an executor's answer carries: each stamp exactly, 'sec.nanosec'."""
    stamps = [(PUSH_STAMP, push_stamp), (FRAME_STAMP, frame_stamp)]
    return [KeyValue(key=k, value=f"{t.sec}.{t.nanosec:09d}") for k, t in stamps if t is not None]


def _seconds_value(status: DiagnosticStatus, key: str) -> float | None:
    for kv in status.values:
        if kv.key == key:
            try:
                return float(kv.value)
            except ValueError:
                return None
    return None


class Outcome(Enum):
    DONE = "done"  # the push was executed; `frame_stamp` shows the world after it
    NOT_EXECUTED = "not executed"  # nothing (or not what was planned) moved
    REJECTED = "rejected"  # the push was refused (outside the envelope, malformed, ...)


_OUTCOMES = {DiagnosticStatus.OK: Outcome.DONE, DiagnosticStatus.WARN: Outcome.NOT_EXECUTED}


@dataclass(frozen=True)
class PushAnswer:
    outcome: Outcome
    push_s: float | None  # the push it answers (None: the executor named none)
    frame_s: float | None  # the first frame after the push (None: none named)
    message: str = ""

    @classmethod
    def from_status(cls, status: DiagnosticStatus) -> "PushAnswer":
        """A /ocmpc/push/status message; any level but OK and WARN is a rejection."""
        return cls(_OUTCOMES.get(status.level, Outcome.REJECTED),
                   _seconds_value(status, PUSH_STAMP), _seconds_value(status, FRAME_STAMP),
                   str(status.message))

    @property
    def executed(self) -> bool:
        return self.outcome is Outcome.DONE

    def answers(self, push_s: float) -> bool:
        """Whether this answers the push stamped `push_s` (an answer naming no push answers
        whichever push is in flight, as executors did before they named theirs)."""
        return self.push_s is None or same_stamp(self.push_s, push_s)

    def observe_from(self, now_s: float) -> float:
        """Frames from this stamp on show the world after the push: the named frame, else the
        answer's arrival."""
        return self.frame_s if self.frame_s is not None else now_s


class Verdict(Enum):
    ANSWERED = "answered"  # the answer to the push in flight
    HELD = "held"  # names a later push than the one in flight (or none is): kept for `sent`
    IGNORED = "ignored"  # late (an earlier push's), a duplicate, or nothing was in flight


class PendingPush:
    """At most one push in flight and its answer, matched by the push's stamp."""

    def __init__(self, timeout_s: float = PUSH_TIMEOUT_S) -> None:
        if not timeout_s > 0:
            raise ValueError(f"push_timeout_s must be positive, got {timeout_s}")
        self.timeout_s = timeout_s
        self.push_s: float | None = None
        self.sent_s: float | None = None  # clock time it was sent (or seen)
        self.answer: PushAnswer | None = None
        self._early: deque[tuple[PushAnswer, float]] = deque(maxlen=5)

    @property
    def in_flight(self) -> bool:
        return self.push_s is not None and self.answer is None

    def sent(self, push_s: float, now_s: float) -> PushAnswer | None:
        """A push went out (replacing one in flight: its sender gave up on it); returns its
        answer if that had arrived first."""
        self.push_s, self.sent_s, self.answer = push_s, now_s, None
        for answer, at_s in list(self._early):
            if answer.push_s is not None and same_stamp(answer.push_s, push_s):
                self._early.remove((answer, at_s))
                self.answer = answer
                return answer
        return None

    def offer(self, answer: PushAnswer, now_s: float) -> Verdict:
        """An answer arrived: is it the one to the push in flight?"""
        if self.in_flight and answer.answers(self.push_s):
            self.answer = answer
            return Verdict.ANSWERED
        if answer.push_s is not None and (self.push_s is None or answer.push_s > self.push_s
                                          + STAMP_TOLERANCE_S):
            self._early.append((answer, now_s))
            return Verdict.HELD
        return Verdict.IGNORED

    def expired(self, now_s: float) -> bool:
        """In flight for longer than the timeout."""
        return self.in_flight and now_s - self.sent_s > self.timeout_s

    def clear(self) -> None:
        """Forget the push (its answer was used, or it was given up)."""
        self.push_s = self.sent_s = self.answer = None
