"""`ros2 run ocmpc_evaluation imp_plan_probe`: what Imp-Plan predicts for a push that helps.

On one-object scenes of the benchmark (same seeds), with the shipped `imp_plan` weights:
1. **Feature space**: how far the start frame's feature lies from the goal frame's (the object
   22.5 cm away) against the feature's own size.
2. **A push that moves the object vs one that misses**: a 5 cm push through the object's centre
   towards its goal, and the same push 15 cm to the side; for each, the predicted feature change
   and the planning cost ||P(g, a) - g_goal||^2 — does the model prefer the push that helps? —
   and, executed in the cell, the true feature change.
3. **The planner's own first push**: `ImplicitMPC.plan` on the start frame; does its push pass
   within reach of the object (its line within the object's radius + the finger's)?
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from .measurement_doc import MeasurementLog


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def probe(seeds: range, model_path: str) -> list[dict]:
    import torch

    from ocmpc_core.image_tensor import rgb_to_tensor
    from ocmpc_core.push_envelope import PushRejected
    from ocmpc_models.implicit_model import ImplicitForwardModel
    from ocmpc_models.weights_file import resolve_weights
    from ocmpc_planner.baselines.implicit_mpc import ImplicitMPC
    from ocmpc_sim_bridge.push_cell import PushCell

    from .scenarios import make_scenario

    model = ImplicitForwardModel.load(resolve_weights(model_path, "ocmpc_planner")).eval()
    cell = PushCell()
    cam = cell.camera
    encode = lambda rgb: model.encode(rgb_to_tensor(rgb))  # noqa: E731
    rows = []
    for seed in seeds:
        sc = make_scenario(cell, "one_object", seed, 0.225)
        rgb = cell.render(depth=False, segmentation=False).rgb
        goal_rgb = cell.goal_image(sc.goal)
        xy, goal_xy, r = sc.start[0, :2], sc.goal[0, :2], sc.radii[0]
        d = (goal_xy - xy) / np.linalg.norm(goal_xy - xy)
        side = np.array([-d[1], d[0]]) * 0.15
        hit = np.stack([xy - d * (r + 0.02), xy - d * (r + 0.02) + d * 0.05])
        env = cell.config.envelope
        miss = hit + side if all(env.contains(p) for p in hit + side) else hit - side
        to_px = lambda p: torch.tensor(  # noqa: E731
            cam.project(np.column_stack([p, np.zeros(2)])), dtype=torch.float32)[None]
        with torch.no_grad():
            g, gg = encode(rgb), encode(goal_rgb)
            row = {"seed": seed, "norm": float(g.norm()), "to_goal": float(((g - gg) ** 2).sum())}
            for name, push in (("hit", hit), ("miss", miss)):
                pred = model.step(g, to_px(push))
                row[f"{name}_pred_change"] = float(((pred - g) ** 2).sum())
                row[f"{name}_cost"] = float(((pred - gg) ** 2).sum())
            mpc = ImplicitMPC(model, cam, cell.config.envelope, seed=seed)
            mpc.start(rgb, None, goal_rgb, None)
            planned = mpc.plan()[0]
        row["plan_passes_m"] = _segment_distance(xy, planned[0], planned[1]) - r - 0.01
        try:
            executed = cell.push(*hit).executed
        except PushRejected:
            executed = False
        if executed:
            with torch.no_grad():
                g1 = encode(cell.render(depth=False, segmentation=False).rgb)
            row["hit_true_change"] = float(((g1 - g) ** 2).sum())
            row["hit_moved_m"] = float(np.linalg.norm(cell.poses()[0, :2] - xy))
        rows.append(row)
    cell.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50, help="one-object scenes")
    ap.add_argument("--seed", type=int, default=1000, help="first scenario seed")
    ap.add_argument("--model", default="models/imp_plan")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    log = MeasurementLog("imp_plan_probe",
                         "What Imp-Plan predicts for a push that helps and one that misses", argv)
    rows = probe(range(a.seed, a.seed + a.seeds), a.model)
    col = lambda k: np.array([r[k] for r in rows if k in r])  # noqa: E731
    log.print(f"{len(rows)} one-object scenes, model {a.model}")
    log.print(f"feature |g| median {np.median(col('norm')):.2f}; ||g_start - g_goal||^2 median "
              f"{np.median(col('to_goal')):.2e} (the object 22.5 cm from its goal)")
    done = [r for r in rows if r.get("hit_true_change", 0.0) > 0]
    pred, true = (np.array([r[k] for r in done]) for k in ("hit_pred_change", "hit_true_change"))
    moved = np.median([r["hit_moved_m"] for r in done]) * 100
    log.print(f"push through the object towards its goal ({len(done)} executed): predicted "
              f"feature change median {np.median(pred):.2e}, true {np.median(true):.2e} "
              f"(predicted / true median {np.median(pred / true):.2f}; the object moved a median "
              f"{moved:.1f} cm)")
    log.print(f"the same push 15 cm to the side (touches nothing): predicted change median "
              f"{np.median(col('miss_pred_change')):.2e}")
    change = (col("hit_cost") - col("to_goal")) / col("to_goal")
    prefer = col("hit_cost") < col("miss_cost")
    log.print(f"planning cost: the helpful push changes it by a median {np.median(change):+.1%}"
              f" (negative: towards the goal); it is cheaper than the miss in "
              f"{prefer.mean() * 100:.0f} % of scenes")
    gap = col("plan_passes_m")
    log.print(f"ImplicitMPC's first push passes within reach of the object in "
              f"{np.mean(gap <= 0) * 100:.0f} % of scenes (median gap {np.median(gap) * 100:.1f} "
              "cm)")
    log.write(a.doc)


if __name__ == "__main__":
    main()
