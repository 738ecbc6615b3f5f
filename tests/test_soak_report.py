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


def test_a_report_reads_as_lines_for_its_page():
    from ocmpc_evaluation.soak_report import report_lines

    report = {
        "summary": "soak: 3 pushes, lost 0, duplicated 0, faults 2, recovered 1, worst memory "
                   "slope 1.0 MB/h", "minutes": 2.0, "seed": 0, "camera": {}, "fault_every_s": 60,
        "commit": "abc1234", "weights": {"forward_in": "00ff"}, "command": "ros2 run x soak",
        "pushes": {"sent": 3, "answered": 3, "lost": 0, "cut_by_fault": 0, "duplicated": 0,
                   "answered_done": 2, "answered_not_executed": 1},
        "episodes": [{"end": "done"}, {"end": "timeout"}], "recordings": [{}],
        "recording": {"executed": 2, "recorded": 2, "recorded_once": 2,
                      "recorded_twice_or_more": 0, "not_recorded": 0,
                      "recorded_from_episodes": 0, "recorded_unmatched": 0},
        "faults": [{"fault": "kill:planner", "recovered_after_s": 3.5},
                   {"fault": "stall_camera", "recovered_after_s": None}],
        "memory_slope_mb_per_h": {"planner": 1.0, "tracker": None},
        "memory_growth_mb": {"planner": 0.5}, "latency_windows": [
            {"from_min": 0.0, "pushes": 3, "p50_ms": 100.0, "p99_ms": 200.0}],
        "cpu_s": {"planner": 12.0}, "restarts": {"planner": 1},
    }
    text = "\n".join(report_lines(report))
    assert text.startswith(report["summary"])
    for said in ("commit abc1234", "forward_in 00ff", "command: ros2 run x soak",
                 "done 2, not executed 1", "episodes: 2 (done 1, timeout 1)",
                 "recorded once 2, twice or more 0, not recorded 0",
                 "fault kill:planner: 1x, a push done after 3.5-3.5 s",
                 "fault stall_camera: 1x, no push within the run after 1", "planner 1.0 (0.5)",
                 "0' 100 / 200 (3)", "restarts: planner 1"):
        assert said in text, said
