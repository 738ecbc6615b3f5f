"""The soak's figures from what it saw: pushes and answers told apart from what faults cut,
memory slopes after the warm-up, latency per window, recovery after a fault."""

import numpy as np

from ocmpc_evaluation.soak_report import (
    PushLedger,
    latency_windows,
    memory_growth_mb,
    memory_slope_mb_per_h,
    recovery_s,
    summary_line,
)


def test_the_ledger_tells_lost_cut_and_duplicated_pushes_apart():
    ledger = PushLedger()
    for k in range(6):
        ledger.push(100.0 + k, at_s=10.0 * k)
    ledger.answer(100.0, "done")
    ledger.answer(101.0, "not executed")
    ledger.answer(101.0, "done")  # a second answer to the same push
    ledger.answer(999.0, "done")  # an answer to a push never seen
    # 102 unanswered with no fault in its 10 s: lost; 103 unanswered, a fault 5 s after it
    # was sent: cut; 104 answered, 105 still in flight at the end
    ledger.answer(104.0, "done")
    counts = ledger.counts(now_s=58.0, in_flight_s=10.0, faults_at_s=[35.0])
    assert counts["sent"] == 6 and counts["answered"] == 3
    assert (counts["lost"], counts["cut_by_fault"], counts["duplicated"]) == (1, 1, 1)
    assert counts["unknown_answers"] == 1
    assert counts["answered_done"] == 2 and counts["answered_not_executed"] == 1
    assert summary_line(counts, 4, 3, 1.25) == (
        "soak: 6 pushes, lost 1, duplicated 1, faults 4, recovered 3, worst memory slope "
        "1.2 MB/h")


def test_memory_slope_and_growth_leave_the_warm_up_out():
    t = np.arange(0.0, 3600.0, 10.0)
    rss = 200.0 + np.where(t < 600.0, t / 6.0, 100.0 + 0.002 * (t - 600.0))  # warm-up, then flat
    assert abs(memory_slope_mb_per_h(t, rss, 600.0) - 7.2) < 1e-6  # 0.002 MB/s
    assert memory_slope_mb_per_h(t, rss, 0.0) > 50  # the warm-up would read as a leak
    assert memory_slope_mb_per_h(t[:3], rss[:3], 0.0) is None  # too short to say
    assert abs(memory_growth_mb(t, rss, 600.0) - 0.002 * (t[-1] - 600.0)) < 1e-6


def test_latency_is_given_per_window_and_recovery_from_the_next_done_push():
    t = np.array([5.0, 100.0, 650.0, 700.0, 1300.0])
    w = latency_windows(t, np.array([100.0, 300.0, 50.0, 70.0, 80.0]), 600.0, start_s=0.0)
    assert [x["pushes"] for x in w] == [2, 2, 1] and w[0]["p50_ms"] == 200.0
    assert recovery_s(60.0, [10.0, 75.0, 90.0]) == 15.0
    assert recovery_s(100.0, [10.0, 75.0]) is None


def test_recorded_pushes_are_matched_to_executed_ones_by_where_they_went():
    from ocmpc_evaluation.soak_report import recording_accounting

    pushes = [(0.5, 0.0, 0.55, 0.0), (0.6, 0.1, 0.6, 0.15), (0.7, -0.1, 0.65, -0.1)]
    episode = [(0.52, 0.02, 0.56, 0.02)]
    rows = np.array([pushes[0], pushes[1], pushes[1], episode[0], (0.0, 0.0, 0.1, 0.1)],
                    np.float32)  # float32 as the shards store them
    got = recording_accounting(pushes, rows, episode)
    assert got == {"executed": 3, "recorded": 5, "recorded_once": 1,
                   "recorded_twice_or_more": 1, "not_recorded": 1,
                   "recorded_from_episodes": 1, "recorded_unmatched": 1}
    assert recording_accounting([], np.zeros((0, 4)))["not_recorded"] == 0
