"""The simulated robot's clock: real time kept across late ticks, errors reported, not fatal."""

import threading
import time

import numpy as np
import pytest

from ocmpc_sim_bridge.realtime_loop import RealTimeLoop


def test_the_loop_hands_late_ticks_the_time_they_missed_and_survives_errors():
    handed, stamps, errors = [], [], []
    slow_once = threading.Event()

    def tick(dt: float) -> None:
        handed.append(dt)
        stamps.append(time.monotonic())
        if len(handed) == 5:
            time.sleep(0.06)  # one tick overruns by six periods
            slow_once.set()
        if len(handed) == 8:
            raise RuntimeError("a bad tick")

    loop = RealTimeLoop(0.01, tick, errors.append).start()
    time.sleep(0.5)
    loop.stop()
    assert slow_once.is_set() and len(handed) > 20  # it went on after the error
    assert [str(e) for e in errors] == ["a bad tick"]
    # simulated time = wall time: each tick is handed the wall time since the one before (at most
    # max_catch_up_s), however late it came (measured between ticks, not against the test's own
    # sleep, which a loaded machine overruns)
    gaps = np.minimum(np.diff(stamps), loop.max_catch_up_s)
    np.testing.assert_allclose(handed[1:], gaps, atol=0.01)
    assert max(handed) == pytest.approx(0.07, abs=0.02) and loop.late_ticks >= 1
    with pytest.raises(ValueError, match="period_s"):
        RealTimeLoop(0.0, tick)
