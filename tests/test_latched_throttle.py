"""The live view's policy for latched topics while a client stays subscribed: a republished
message (new stamp, same content) is not sent again; a changed one at most every period."""

from ocmpc_bringup.latched_throttle import LatchedThrottle


def _stamped(sec: int, body: bytes) -> bytes:
    """CDR of a header-first message: encapsulation, stamp (sec, nanosec), then the rest."""
    return b"\x00\x01\x00\x00" + sec.to_bytes(4, "little") + b"\x00" * 4 + body


def test_a_message_republished_with_a_new_stamp_is_not_relayed_again():
    t = LatchedThrottle(period_s=10.0, stamped=True)
    assert t.offer(_stamped(1, b"goal"), 0.0) == _stamped(1, b"goal")
    for k in range(2, 30):  # the goal publisher, every second
        assert t.offer(_stamped(k, b"goal"), float(k)) is None
        assert t.due(float(k)) is None


def test_a_changed_message_waits_for_its_period_and_only_the_newest_goes():
    t = LatchedThrottle(period_s=10.0, stamped=True)
    assert t.offer(_stamped(0, b"match-0"), 0.0) is not None
    assert t.offer(_stamped(1, b"match-1"), 1.0) is None  # redrawn every second: held back
    assert t.offer(_stamped(2, b"match-2"), 2.0) is None
    assert t.due(9.0) is None
    assert t.due(10.0) == _stamped(2, b"match-2")  # the newest, once the period is over
    assert t.due(11.0) is None


def test_without_a_header_the_whole_message_is_compared():
    t = LatchedThrottle(period_s=0.0, stamped=False)
    assert t.offer(_stamped(1, b"tf"), 0.0) is not None
    assert t.offer(_stamped(2, b"tf"), 1.0) is not None  # bytes 4-12 are data here
    assert t.offer(_stamped(2, b"tf"), 2.0) is None
