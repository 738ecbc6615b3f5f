"""What a soak run measured, reduced to its figures (no rclpy: tested on its own): every push and
its answers, each process's resident memory over time, frame -> push latency, and the faults with
how long until the cell pushed again."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PushLedger:
    """Every push seen on the push topic (by header stamp) and every answer naming one."""

    sent: dict[float, float] = field(default_factory=dict)  # push stamp -> when seen (monotonic)
    answers: dict[float, list[str]] = field(default_factory=dict)  # push stamp -> outcomes
    where: dict[float, tuple] = field(default_factory=dict)  # push stamp -> (sx, sy, ex, ey) m

    def push(self, stamp_s: float, at_s: float, xy: tuple | None = None) -> None:
        self.sent.setdefault(round(stamp_s, 6), at_s)
        if xy is not None:
            self.where.setdefault(round(stamp_s, 6), tuple(xy))

    def done_between(self, start_s: float, end_s: float) -> list[tuple]:
        """Where each push sent in [start_s, end_s] (monotonic) went that was answered done."""
        return [self.where[s] for s, at in self.sent.items() if start_s <= at <= end_s
                and s in self.where and self.answers.get(s, [""])[0] == "done"]

    def answer(self, stamp_s: float, outcome: str) -> None:
        self.answers.setdefault(round(stamp_s, 6), []).append(outcome)

    def counts(self, now_s: float, in_flight_s: float,
               faults_at_s: list[float] = ()) -> dict[str, int]:
        """sent, answered (once or more), lost (no answer after `in_flight_s` though no fault
        came while it was in flight), cut_by_fault (no answer, and a fault came then: a killed
        executor answers nothing), duplicated (answered more than once), and the first answers
        by outcome."""
        answered = [s for s in self.sent if s in self.answers]
        unanswered = [at for s, at in self.sent.items()
                      if s not in self.answers and now_s - at > in_flight_s]
        cut = [at for at in unanswered if any(at <= f <= at + in_flight_s for f in faults_at_s)]
        outcomes = Counter(self.answers[s][0] for s in answered)
        return {"sent": len(self.sent), "answered": len(answered),
                "lost": len(unanswered) - len(cut), "cut_by_fault": len(cut),
                "duplicated": sum(len(self.answers[s]) > 1 for s in answered),
                "unknown_answers": sum(s not in self.sent for s in self.answers),
                **{f"answered_{k.replace(' ', '_')}": v for k, v in outcomes.items()}}


def recording_accounting(executed: list[tuple], recorded: np.ndarray, others: list[tuple] = (),
                         tol_m: float = 1e-4) -> dict[str, int]:
    """The executed pushes of the recording phases against the pushes the recorder wrote as
    executed (`actions_m` rows [sx, sy, ex, ey], float32 in the shards), matched by where they
    went: recorded once, more than once, not at all; recorded rows that are `others` (the
    episodes' pushes: the recorder keeps what any planner does) and rows that match no push."""
    done = np.asarray(executed, float).reshape(-1, 4)
    rows = np.asarray(recorded, float).reshape(-1, 4)
    other = np.asarray(others, float).reshape(-1, 4)

    def matches(pushes: np.ndarray) -> np.ndarray:  # (pushes, rows)
        return np.abs(pushes[:, None, :] - rows[None, :, :]).max(axis=2) <= tol_m

    mine, theirs = matches(done), matches(other)
    per_push = mine.sum(axis=1)
    return {"executed": len(done), "recorded": len(rows),
            "recorded_once": int((per_push == 1).sum()),
            "recorded_twice_or_more": int((per_push > 1).sum()),
            "not_recorded": int((per_push == 0).sum()),
            "recorded_from_episodes": int((~mine.any(axis=0) & theirs.any(axis=0)).sum()),
            "recorded_unmatched": int((~mine.any(axis=0) & ~theirs.any(axis=0)).sum())}


def memory_slope_mb_per_h(times_s: np.ndarray, rss_mb: np.ndarray, skip_s: float) -> float | None:
    """Least-squares slope of resident memory after the first `skip_s` (warm-up: imports, the
    compile, caches); None with fewer than 3 samples or under a minute of them."""
    t, m = np.asarray(times_s, float), np.asarray(rss_mb, float)
    keep = t >= t[0] + skip_s if len(t) else t.astype(bool)
    t, m = t[keep], m[keep]
    if len(t) < 3 or t[-1] - t[0] < 60.0:
        return None
    return float(np.polyfit(t / 3600.0, m, 1)[0])


def memory_growth_mb(times_s: np.ndarray, rss_mb: np.ndarray, skip_s: float) -> float:
    """Resident memory at the last sample minus the first after `skip_s` (0: too few)."""
    t, m = np.asarray(times_s, float), np.asarray(rss_mb, float)
    after = m[t >= t[0] + skip_s] if len(t) else m
    return float(after[-1] - after[0]) if len(after) >= 2 else 0.0


def latency_windows(times_s: np.ndarray, latency_ms: np.ndarray, window_s: float,
                    start_s: float) -> list[dict]:
    """p50 / p99 of frame -> push latency per window of `window_s` from `start_s`."""
    t, v = np.asarray(times_s, float), np.asarray(latency_ms, float)
    out = []
    if not len(t):
        return out
    for k in range(int((t.max() - start_s) // window_s) + 1):
        lo = start_s + k * window_s
        w = v[(t >= lo) & (t < lo + window_s)]
        if len(w):
            out.append({"from_min": round(k * window_s / 60.0, 1), "pushes": int(len(w)),
                        "p50_ms": float(np.percentile(w, 50)),
                        "p99_ms": float(np.percentile(w, 99))})
    return out


def recovery_s(fault_at_s: float, done_at_s: list[float]) -> float | None:
    """Seconds from a fault to the first push answered done after it (None: none came)."""
    after = [t for t in done_at_s if t > fault_at_s]
    return min(after) - fault_at_s if after else None


def summary_line(counts: dict[str, int], faults: int, recovered: int,
                 worst_slope: float | None) -> str:
    """The report's last line, for scripts."""
    slope = "n/a" if worst_slope is None else f"{worst_slope:.1f}"
    return (f"soak: {counts['sent']} pushes, lost {counts['lost']}, duplicated "
            f"{counts['duplicated']}, faults {faults}, recovered {recovered}, worst memory slope "
            f"{slope} MB/h")


def report_lines(report: dict) -> list[str]:
    """What a soak report says, a line each, for its results page (`soak --doc`)."""
    c, lines = report["pushes"], [report["summary"]]
    cam = report.get("camera") or {}
    cut = " (interrupted)" if report.get("interrupted") else ""
    lines.append(f"ran {report['minutes']} min{cut}, seed {report['seed']}, camera "
                 f"{cam.get('camera', 'kinect2_qhd')} noise "
                 f"{cam.get('noise', 'kinect2')}, a fault every {report.get('fault_every_s')} s"
                 f"; commit {report.get('commit', 'not recorded')}")
    if command := report.get("command"):
        lines.append(f"command: {command}")
    if weights := report.get("weights"):
        lines.append("weights (sha256): " + ", ".join(f"{k} {v}" for k, v in weights.items()))
    answered = ", ".join(f"{k[len('answered_'):].replace('_', ' ')} {v}"
                         for k, v in sorted(c.items()) if k.startswith("answered_"))
    lines.append(f"pushes: sent {c['sent']}, answered {c['answered']} ({answered}), lost "
                 f"{c['lost']}, cut by a fault {c.get('cut_by_fault', 0)}, duplicated "
                 f"{c['duplicated']}, answers to unknown pushes {c.get('unknown_answers', 0)}")
    ends = Counter(e["end"] for e in report["episodes"])
    lines.append(f"episodes: {len(report['episodes'])} ("
                 + ", ".join(f"{k} {v}" for k, v in sorted(ends.items())) + ")")
    if r := report.get("recording"):
        lines.append(f"recording phases: {len(report['recordings'])}; their executed pushes "
                     f"{r['executed']}: recorded once {r['recorded_once']}, twice or more "
                     f"{r['recorded_twice_or_more']}, not recorded {r['not_recorded']}; "
                     f"the recorder's copies of episode pushes {r['recorded_from_episodes']}, "
                     f"rows matching no push {r['recorded_unmatched']}")
    faults = report["faults"]
    for kind in sorted({f["fault"] for f in faults}):
        mine = [f for f in faults if f["fault"] == kind]
        took = [f["recovered_after_s"] for f in mine if f.get("recovered_after_s") is not None]
        skipped = sum("skipped" in f for f in mine)
        never = sum(f.get("recovered_after_s") is None and "skipped" not in f for f in mine)
        lines.append(f"fault {kind}: {len(mine)}x" + (f", skipped {skipped}" if skipped else "")
                     + (f", a push done after {min(took):.1f}-{max(took):.1f} s" if took else "")
                     + (f", no push within the run after {never}" if never else ""))
    lines.append("memory slope after the warm-up, MB/h (growth MB): " + ", ".join(
        f"{n} {s:.1f} ({report.get('memory_growth_mb', {}).get(n, 0.0):.1f})"
        for n, s in report["memory_slope_mb_per_h"].items() if s is not None))
    lines.append("frame -> push p50 / p99 ms per 10 min: " + "; ".join(
        f"{w['from_min']:.0f}' {w['p50_ms']:.0f} / {w['p99_ms']:.0f} ({w['pushes']})"
        for w in report["latency_windows"]))
    if hours := report.get("latency_hours"):
        lines.append("frame -> push p50 / p99 ms per hour: " + "; ".join(
            f"{w['from_min']:.0f}' {w['p50_ms']:.0f} / {w['p99_ms']:.0f} ({w['pushes']})"
            for w in hours))
    lines.append("CPU s: " + ", ".join(f"{n} {v:.0f}" for n, v in report["cpu_s"].items())
                 + "; restarts: " + ", ".join(f"{n} {v}" for n, v in report["restarts"].items()))
    return lines
