"""The shared push-envelope check: what is refused, why, and that clipping always satisfies it."""

import numpy as np
import pytest

from ocmpc_core.push_envelope import PushEnvelope, PushRejected

ENV = PushEnvelope(0.4, 0.9, -0.25, 0.25, 0.05)


def test_accepts_a_push_inside():
    start, end = ENV.check([0.6, 0.0], [0.63, 0.03])
    assert start.tolist() == [0.6, 0.0] and end.tolist() == [0.63, 0.03]


@pytest.mark.parametrize(
    "start, end, reason",
    [
        ([0.3, 0.0], [0.32, 0.0], "start .* outside the workspace"),
        ([0.6, 0.0], [0.6, 0.26], "end .* outside the workspace"),
        ([0.6, 0.0], [0.66, 0.0], "length 0.060 m exceeds the maximum 0.050"),
        ([np.nan, 0.0], [0.6, 0.0], "start is not finite"),
        ([0.6, 0.0], [0.6, np.inf], "end is not finite"),
        ([0.6, 0.0, 0.1], [0.6, 0.0], r"must be \(x, y\)"),
    ],
)
def test_refuses_with_the_reason(start, end, reason):
    with pytest.raises(PushRejected, match=reason):
        ENV.check(start, end)


def test_clipped_pushes_always_pass():
    rng = np.random.default_rng(0)
    starts = rng.uniform(-1, 2, (500, 2))
    ends = starts + rng.normal(0, 0.2, (500, 2))
    for s, e in zip(*ENV.clip(starts, ends)):
        ENV.check(s, e)


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="empty"):
        PushEnvelope(0.9, 0.4, -0.2, 0.2, 0.05)
    with pytest.raises(ValueError, match="positive"):
        PushEnvelope(max_length_m=0.0)
