"""A short soak of the cell with the arm (about 90 s): an episode and a recording phase under
ProcessGraph's supervision while faults hit every 15 s (a recorder restart, a controller that
rejects every trajectory for 5 s, the executor SIGKILLed). Fails on a lost or duplicated push, a
fault not followed by a done push within 60 s or not injected, a node that did not come back, a
push recorded twice or a recorded push never executed, or a long-lived node growing by more
than 150 MB after its warm-up (a leak that size in 90 s would be ~6 GB an hour)."""

import pytest

from ocmpc_evaluation.soak import RECOVERY_LIMIT_S, Soak

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_a_short_soak_loses_no_push_and_recovers_from_every_fault(tmp_path):
    soak = Soak(tmp_path, minutes=1.5, seed=0, fault_every_s=15.0, record_pushes=5,
                episode_timeout_s=45.0, max_steps=6, camera={"camera": "model", "noise": "none"},
                quiet_end_s=40.0, pushes_per_video=5,
                faults=["restart_recorder", "controller_rejects", "kill:push_executor"])
    report = soak.run()
    said = {k: report[k] for k in ("summary", "pushes", "episodes", "recordings", "recording",
                                   "faults", "restarts", "memory_growth_mb")}
    counts, faults = report["pushes"], report["faults"]
    assert counts["sent"] >= 5 and counts["answered_done"] >= 3, said
    assert counts["lost"] == 0 and counts["duplicated"] == 0, said
    measured = [f for f in faults if "skipped" not in f]
    assert len(measured) >= 2, said
    # the controller fault was injected and cleared (the bridge takes the switch at runtime)
    assert all(f["set"] and f["cleared"] for f in measured if f["fault"] == "controller_rejects")
    assert all(f["recovered_after_s"] is not None and f["recovered_after_s"] <= RECOVERY_LIMIT_S
               for f in measured), said
    killed = [f["fault"].split(":")[1] for f in measured if f["fault"].startswith("kill:")]
    assert all(report["restarts"].get(name, 0) >= 1 for name in killed), said
    assert max(report["memory_growth_mb"].values()) < 150.0, said
    # what the recorder wrote is what was executed, each push once (matched by where it went)
    recording = report["recording"]
    assert recording["recorded_twice_or_more"] == 0 and recording["recorded_unmatched"] == 0, said
    assert report["summary"].startswith(f"soak: {counts['sent']} pushes, lost 0, duplicated 0")
