"""The push contract's answer side (`ocmpc_core/push_answer.py`): parsing a status once, and the
push in flight matching its own answer. Pure; no rclpy."""

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from ocmpc_core.push_answer import (
    FRAME_STAMP,
    PUSH_STAMP,
    Outcome,
    PendingPush,
    PushAnswer,
    Verdict,
    answer_values,
)


def status(level, push_s=None, frame_s=None, extra=()) -> DiagnosticStatus:
    stamps = ((PUSH_STAMP, push_s), (FRAME_STAMP, frame_s))
    values = [KeyValue(key=k, value=f"{v:.9f}") for k, v in stamps if v is not None]
    return DiagnosticStatus(level=level, message="m", values=values + list(extra))


@pytest.mark.parametrize("msg, outcome, push_s, frame_s", [
    (status(DiagnosticStatus.OK, 10.0, 12.5), Outcome.DONE, 10.0, 12.5),
    (status(DiagnosticStatus.WARN, 10.0), Outcome.NOT_EXECUTED, 10.0, None),
    (status(DiagnosticStatus.ERROR, 10.0), Outcome.REJECTED, 10.0, None),
    (status(DiagnosticStatus.STALE, 10.0), Outcome.REJECTED, 10.0, None),  # anything else
    (status(DiagnosticStatus.OK), Outcome.DONE, None, None),  # an executor naming no push
    (status(DiagnosticStatus.OK, extra=[KeyValue(key=PUSH_STAMP, value="soon")]), Outcome.DONE,
     None, None),  # a stamp that is no number names nothing
])
def test_a_status_is_parsed_once_into_an_answer(msg, outcome, push_s, frame_s):
    a = PushAnswer.from_status(msg)
    assert (a.outcome, a.push_s, a.frame_s, a.message) == (outcome, push_s, frame_s, "m")
    assert a.executed == (outcome is Outcome.DONE)
    assert a.observe_from(99.0) == (frame_s if frame_s is not None else 99.0)


def test_executors_write_each_stamp_exactly():
    push, frame = Time(sec=1797503559, nanosec=407302999), Time(sec=1797503560, nanosec=5)
    values = answer_values(push, frame)
    assert [(v.key, v.value) for v in values] == [(PUSH_STAMP, "1797503559.407302999"),
                                                  (FRAME_STAMP, "1797503560.000000005")]
    assert [v.key for v in answer_values(push, None)] == [PUSH_STAMP]
    a = PushAnswer.from_status(DiagnosticStatus(level=DiagnosticStatus.OK, values=values))
    assert a.answers(push.sec + push.nanosec * 1e-9)  # the push's own float seconds


def answer(push_s, frame_s=None, outcome=Outcome.DONE) -> PushAnswer:
    return PushAnswer(outcome, push_s, frame_s)


# (events before the check, the offered answer, its verdict, in flight afterwards)
CASES = {
    "its own answer": ([("sent", 20.0)], answer(20.0, 21.0), Verdict.ANSWERED, False),
    "the same stamp through a decimal string": ([("sent", 20.0)], answer(20.0 + 4e-7),
                                                Verdict.ANSWERED, False),
    "an answer naming no push": ([("sent", 20.0)], answer(None), Verdict.ANSWERED, False),
    "late: an earlier push's": ([("sent", 10.0), ("sent", 20.0)], answer(10.0),
                                Verdict.IGNORED, True),
    "foreign: a push never sent": ([("sent", 20.0)], answer(25.0), Verdict.HELD, True),
    "duplicate": ([("sent", 20.0), ("offer", answer(20.0))], answer(20.0), Verdict.IGNORED,
                  False),
    "nothing in flight, naming none": ([], answer(None), Verdict.IGNORED, False),
}


@pytest.mark.parametrize("case", CASES)
def test_the_push_in_flight_takes_only_its_own_answer(case):
    events, offered, verdict, in_flight = CASES[case]
    pending = PendingPush(timeout_s=5.0)
    for kind, value in events:
        pending.sent(value, 0.0) if kind == "sent" else pending.offer(value, 0.0)
    assert pending.offer(offered, 1.0) is verdict, case
    assert pending.in_flight == in_flight, case
    if verdict is Verdict.ANSWERED:
        assert pending.answer is offered


def test_an_early_answer_is_held_until_its_push_is_registered():
    pending = PendingPush(timeout_s=5.0)
    early = answer(4.0, 4.2)
    assert pending.offer(early, 4.3) is Verdict.HELD  # two topics, no order between them
    assert pending.sent(4.0, 4.4) is early and not pending.in_flight
    assert pending.sent(10.0, 10.0) is None and pending.in_flight  # nothing held for this one


def test_a_missing_answer_expires_the_push_once_the_timeout_passed():
    pending = PendingPush(timeout_s=5.0)
    assert not pending.expired(100.0)  # nothing sent
    pending.sent(1.0, now_s=100.0)
    assert not pending.expired(105.0) and pending.expired(105.1)
    pending.clear()
    assert not pending.in_flight and not pending.expired(200.0)
    with pytest.raises(ValueError, match="push_timeout_s must be positive"):
        PendingPush(timeout_s=0.0)


def test_a_pusher_names_every_other_node_that_publishes_pushes():
    from types import SimpleNamespace

    from ocmpc_core.node_runtime import other_push_publisher, push_publishers

    class Node:  # what rclpy's Node answers, for a planner in /cell_a beside a stray script
        def __init__(self, publishers):
            self.publishers, self.asked = publishers, []

        def get_namespace(self):
            return "/cell_a"

        def get_name(self):
            return "planner"

        def get_publishers_info_by_topic(self, topic):
            self.asked.append(topic)
            return [SimpleNamespace(node_namespace=ns, node_name=n) for ns, n in self.publishers]

    alone = Node([("/cell_a", "planner"), ("/cell_a", "planner")])  # two publishers, one node
    assert other_push_publisher(alone) is None and alone.asked == ["/cell_a/ocmpc/push"]
    beside = Node([("/cell_a", "planner"), ("/", "stray_script")])
    assert push_publishers(beside) == ["/cell_a/planner", "/stray_script"]
    assert other_push_publisher(beside).startswith(
        "not pushing: /stray_script also publishes on /cell_a/ocmpc/push")
    # an endpoint discovered before its node's name (rmw's placeholder): a node of its own, each
    unnamed = Node([("/cell_a", "planner"), ("_NODE_NAMESPACE_UNKNOWN_", "_NODE_NAME_UNKNOWN_"),
                    ("_NODE_NAMESPACE_UNKNOWN_", "_NODE_NAME_UNKNOWN_")])
    assert push_publishers(unnamed) == ["/cell_a/planner", "(a node discovery has not named yet)",
                                        "(a node discovery has not named yet)"]
    assert "(a node discovery has not named yet)" in other_push_publisher(unnamed)
