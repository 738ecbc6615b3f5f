"""Benchmark metrics (paper section 4.2, Figs. 5 and 7), computed from ground-truth object
positions.

An episode's record is the true distance of every object to its goal after each push (row 0:
before the first push). An episode that ended early (the controller's own estimate said done)
holds its last row for the rest of the curve, since the objects stay where they are. Success =
every object within the threshold at the end of the episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SUCCESS_THRESHOLDS_M = (0.02, 0.05)


@dataclass
class EpisodeRecord:
    scenario: str
    method: str
    seed: int
    distances_m: np.ndarray  # (pushes + 1, N)
    plan_ms: list[float] = field(default_factory=list)
    refused_pushes: int = 0  # pushes the cell did not execute (finger would land on an object)
    arm_link_contacts: int = 0  # robot "sawyer": sim steps an arm link (not the finger) touched
    # the table or an object
    robot_s: float = 0.0  # robot "sawyer": simulated seconds the arm moved (all pushes)
    # per object: the farthest it was from its start during the episode (m): what a blocker or a
    # tool object suffered (empty in logs written before it was recorded)
    max_displacement_m: list[float] = field(default_factory=list)
    goal_objects: tuple[int, ...] = ()  # the objects success and the curve count (empty: all)

    @property
    def pushes(self) -> int:
        return len(self.distances_m) - 1

    def curve(self, steps: int) -> np.ndarray:
        """(steps + 1,) mean-over-objects distance, the last value held after an early stop."""
        d = np.asarray(self.distances_m, dtype=np.float64)
        if len(d) > steps + 1:
            raise ValueError(
                f"episode has {len(d) - 1} pushes, more than the {steps} steps asked for"
            )
        held = np.concatenate([d, np.repeat(d[-1:], steps + 1 - len(d), axis=0)])
        return self.goal_columns(held).mean(axis=1)

    def succeeded(self, threshold_m: float) -> bool:
        return bool((self.goal_columns(np.asarray(self.distances_m))[-1] < threshold_m).all())

    def goal_columns(self, d: np.ndarray) -> np.ndarray:
        """The columns of per-object rows (pushes + 1, N) that the task scores."""
        return d[:, list(self.goal_objects)] if self.goal_objects else d

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "method": self.method,
            "seed": self.seed,
            "distances_m": np.round(np.asarray(self.distances_m), 5).tolist(),
            "plan_ms": [round(t, 2) for t in self.plan_ms],
            "refused_pushes": self.refused_pushes,
            "arm_link_contacts": self.arm_link_contacts,
            "robot_s": round(self.robot_s, 2),
            **({"max_displacement_m": [round(float(v), 5) for v in self.max_displacement_m]}
               if self.max_displacement_m else {}),
            **({"goal_objects": list(self.goal_objects)} if self.goal_objects else {}),
        }

    def outcome(self) -> dict:
        """What the episode did, without how long it took (planning and robot times differ
        from run to run and machine to machine; the pushes' effects must not)."""
        return {k: v for k, v in self.to_json().items() if k not in ("plan_ms", "robot_s")}


def summarise(records: list[EpisodeRecord], steps: int, seed: int) -> dict:
    """One results row for a (scenario, method) cell of the table; the JSON keys the issue
    fixes.
    """
    if not records:
        raise ValueError("no episodes to summarise")
    if len({(r.scenario, r.method) for r in records}) != 1:
        raise ValueError("summarise takes the episodes of one (scenario, method) pair")
    first = np.concatenate([r.goal_columns(np.asarray(r.distances_m))[0] for r in records])
    last = np.concatenate([r.goal_columns(np.asarray(r.distances_m))[-1] for r in records])
    plan_ms = [t for r in records for t in r.plan_ms]
    row = {
        "scenario": records[0].scenario,
        "method": records[0].method,
        "episodes": len(records),
        "seed": seed,
        "steps": steps,
        "mean_initial_distance_m": float(first.mean()),
        "mean_final_distance_m": float(last.mean()),
        "distance_curve_m": np.round(
            np.mean([r.curve(steps) for r in records], axis=0), 5
        ).tolist(),
        "pushes_mean": float(np.mean([r.pushes for r in records])),
        "plan_ms_median": float(np.median(plan_ms)) if plan_ms else float("nan"),
        "refused_pushes_mean": float(np.mean([r.refused_pushes for r in records])),
        "arm_link_contacts": int(sum(r.arm_link_contacts for r in records)),
        "robot_s_per_push": float(sum(r.robot_s for r in records)
                                  / max(1, sum(r.pushes for r in records))),
    }
    for t in SUCCESS_THRESHOLDS_M:
        row[f"success_rate_{round(t * 100)}cm"] = float(np.mean([r.succeeded(t) for r in records]))
    moved = [r.max_displacement_m for r in records if r.max_displacement_m]
    if len(moved) == len(records):  # per object, over the episodes
        row["max_displacement_median_m"] = np.round(np.median(moved, axis=0), 5).tolist()
    return row
