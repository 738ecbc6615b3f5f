"""`ros2 run ocmpc_evaluation interaction_probe`: does the learned interaction reach the plan?

On the `around` scenario (the mover's straight path runs through a blocker that must stay), two
measurements:
1. **Contact pushes**: the mover placed just short of the blocker on that path and pushed 5 cm
   straight at it, in the simulated cell. For each forward model: how much of the blocker's true
   displacement it predicts, and what the predicted shove costs the planner against what the push
   gains on the mover, under the MPC's squared-distance location cost and under an unsquared one.
2. **Episodes** (with `--episodes-json`, a benchmark run that has `around`): per method, how often
   the blocker was ever more than 2 cm from its start, and success.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from .measurement_doc import MeasurementLog

MODELS = {"ocmpc (IN)": "models/forward_in", "w/o IN": "models/forward_no_in"}


def contact_pushes(seeds: range, gap_factor: float, length_m: float) -> list[dict]:
    """One straight push of the mover into the blocker per seed: true and predicted motion."""
    import torch

    from ocmpc_core.image_tensor import rgb_to_tensor
    from ocmpc_core.push_envelope import PushRejected
    from ocmpc_models.forward_model import ForwardModel
    from ocmpc_sim_bridge.push_cell import PushCell

    from .scenarios import make_scenario

    cell = PushCell()
    models = {name: ForwardModel.load(path).eval() for name, path in MODELS.items()}
    rows = []
    for seed in seeds:
        sc = make_scenario(cell, "around", seed, 0.225)
        d = sc.goal[0, :2] - sc.start[0, :2]
        d /= np.linalg.norm(d)
        poses = sc.start.copy()  # the mover just short of the blocker, on its way to its goal
        poses[0, :2] = sc.start[1, :2] - d * gap_factor * sc.radii.sum()
        cell.reset(seed, n_objects=2, shapes=sc.shapes, poses=poses)
        before, heights = cell.poses(), [o.height for o in cell.objects]
        start = before[0, :2] - d * (sc.radii[0] + 0.015)
        end = start + d * length_m
        project = lambda xy: cell.camera.project(np.column_stack([xy, heights]))  # noqa: E731
        rgb, b = cell.render().rgb, project(before[:, :2])
        goal_px = project(np.stack([sc.goal[0, :2], sc.start[1, :2]]))
        try:
            if not cell.push(start, end).executed:
                continue
        except PushRejected:  # the start would leave the workspace
            continue
        moved_px = np.linalg.norm(project(cell.poses()[:, :2])[1] - b[1])
        row = {"seed": seed, "true_px": float(moved_px)}
        push_px = cell.camera.project(np.column_stack([np.stack([start, end]), [0.0, 0.0]]))
        for name, model in models.items():
            with torch.no_grad():
                state = model.encode(rgb_to_tensor(rgb), torch.tensor(b).float()[None],
                                     torch.ones(1, 2, dtype=torch.bool))
                nb = model.step(state, torch.tensor(push_px).float()[None]).b[0].numpy()
            dist = np.linalg.norm(b - goal_px, axis=1)
            dist_next = np.linalg.norm(nb - goal_px, axis=1)
            row[name] = {
                "predicted_px": float(np.linalg.norm(nb[1] - b[1])),
                # squared (the MPC's cost) and unsquared: the mover's gain, the blocker's penalty
                "gain_sq": float(dist[0] ** 2 - dist_next[0] ** 2),
                "penalty_sq": float(dist_next[1] ** 2 - dist[1] ** 2),
                "gain_lin": float(dist[0] - dist_next[0]),
                "penalty_lin": float(dist_next[1] - dist[1]),
            }
        rows.append(row)
    cell.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="contact pushes (scenario seeds)")
    ap.add_argument("--seed", type=int, default=1000, help="first scenario seed")
    ap.add_argument("--gap", type=float, default=0.65,
                    help="mover-blocker centre distance as a fraction of their bounding radii")
    ap.add_argument("--episodes-json", default=None, help="a benchmark --json with `around`")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    log = MeasurementLog("interaction_probe", "Does the learned interaction reach the plan? "
                         "(`around`)", argv)
    rows = contact_pushes(range(a.seed, a.seed + a.seeds), a.gap, 0.05)
    moved = [r for r in rows if r["true_px"] > 1.0]
    true = np.array([r["true_px"] for r in moved])
    log.print(f"contact pushes: {len(rows)} executed, {len(moved)} moved the blocker > 1 px; its "
              f"true displacement median {np.median(true):.1f} px")
    for name in MODELS:
        m = [r[name] for r in moved]
        pred = np.array([x["predicted_px"] for x in m])
        sq = np.array([x["penalty_sq"] / max(x["gain_sq"], 1e-9) for x in m])
        lin = np.array([x["penalty_lin"] / max(x["gain_lin"], 1e-9) for x in m])
        log.print(
            f"  {name}: predicts {np.median(pred / true) * 100:.0f} % (median) of the blocker's "
            f"displacement, error {np.median(np.abs(pred - true)):.1f} px; predicted shove / the "
            f"push's gain on the mover, squared cost: median {np.median(sq):.2f} (the shove "
            f"outweighs the gain in {np.mean(sq > 1) * 100:.0f} %), unsquared: median "
            f"{np.median(lin):.2f} ({np.mean(lin > 1) * 100:.0f} %)"
        )
    if a.episodes_json:
        episodes = [e for e in json.load(open(a.episodes_json))["episodes"]
                    if e["scenario"] == "around"]
        for method in dict.fromkeys(e["method"] for e in episodes):
            d = [np.asarray(e["distances_m"]) for e in episodes if e["method"] == method]
            blocker = np.array([x[:, 1].max() for x in d])
            log.print(
                f"  around, {method} ({len(d)} episodes): blocker ever > 2 cm from its start in "
                f"{np.mean(blocker > 0.02) * 100:.0f} %, median largest displacement "
                f"{np.median(blocker) * 100:.1f} cm; success 2 cm "
                f"{np.mean([(x[-1] < 0.02).all() for x in d]) * 100:.0f} %"
            )
    log.write(a.doc)


if __name__ == "__main__":
    main()
