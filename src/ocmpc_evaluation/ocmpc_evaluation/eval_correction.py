"""`ros2 run ocmpc_evaluation eval_correction`: the paper's correction ablation (Fig. 10, left).

On every 10-push window of held-out videos, from the true state at t: unroll the forward model
open loop (no correction), or closed loop — after each push, correct the predicted centres with C
on the new image (template: the window's first frame) and re-encode the features there, as the MPC
loop does. Reports the mean centre error after each push, writes JSON and a plot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from ocmpc_core.push_dataset import DatasetError
from ocmpc_core.transition_data import TransitionData
from ocmpc_models.correction_model import CorrectionModel
from ocmpc_models.forward_model import ForwardModel
from ocmpc_models.weights_file import WeightsError


@torch.no_grad()
def correction_ablation(
    data: TransitionData,
    model: ForwardModel,
    correction: CorrectionModel,
    horizon: int = 10,
    batch: int = 128,
) -> dict:
    videos, starts = np.meshgrid(
        np.arange(data.videos), np.arange(data.steps - horizon + 1), indexing="ij"
    )
    videos, starts = videos.ravel(), starts.ravel()
    open_err, closed_err = [], []
    for i in range(0, len(videos), batch):
        w = data.windows(videos[i : i + batch], starts[i : i + batch], horizon)
        mask, images, truth = w["mask"], w["images"], w["b"]
        x_open = x_closed = model.encode(images[:, 0], truth[:, 0], mask)
        templates = correction.templates(images[:, 0], truth[:, 0])
        e_open, e_closed = [], []
        for k in range(horizon):
            a = w["actions"][:, k]
            x_open = model.step(x_open, a)
            pred = model.step(x_closed, a)
            b = correction.correct(templates, images[:, k + 1], pred.b, mask)
            x_closed = model.encode(images[:, k + 1], b, mask)
            e_open.append(torch.linalg.norm(x_open.b - truth[:, k + 1], dim=-1))
            e_closed.append(torch.linalg.norm(x_closed.b - truth[:, k + 1], dim=-1))
        m = mask[:, None, :].expand(-1, horizon, -1).numpy()
        open_err.append(np.where(m, torch.stack(e_open, 1).numpy(), np.nan))
        closed_err.append(np.where(m, torch.stack(e_closed, 1).numpy(), np.nan))
    open_err, closed_err = np.concatenate(open_err), np.concatenate(closed_err)
    return {
        "windows": int(len(videos)),
        "steps": list(range(1, horizon + 1)),
        "error_px_without_correction": np.nanmean(open_err, axis=(0, 2)).tolist(),
        "error_px_with_correction": np.nanmean(closed_err, axis=(0, 2)).tolist(),
    }


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(
        result["steps"], result["error_px_without_correction"], "o-", label="w/o C (open loop)"
    )
    ax.plot(
        result["steps"],
        result["error_px_with_correction"],
        "o-",
        label="with C (intermediate images)",
    )
    ax.set_xlabel("pushes unrolled")
    ax.set_ylabel("mean centre error (px)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="held-out collection folder")
    ap.add_argument("--model", required=True, help="forward-model weights stem")
    ap.add_argument("--correction", required=True, help="correction-model weights stem")
    ap.add_argument("--json", default="out/eval_correction/correction_ablation.json")
    ap.add_argument("--max-videos", type=int, default=None)
    ap.add_argument("--card", default=None, help="model card to (re)write the ablation section of")
    a = ap.parse_args(argv)
    try:
        data = TransitionData.load(a.data, max_videos=a.max_videos)
        model, correction = ForwardModel.load(a.model), CorrectionModel.load(a.correction)
    except (DatasetError, WeightsError) as exc:
        print(f"eval_correction: {exc}", file=sys.stderr)
        return 2
    result = {
        "data": a.data,
        "model": a.model,
        "correction": a.correction,
        **correction_ablation(data, model, correction),
    }
    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    plot(result, out.with_suffix(".png"))
    without, with_c = (
        result["error_px_without_correction"][-1],
        result["error_px_with_correction"][-1],
    )
    if a.card:
        marker = "## Correction ablation (eval_correction)"
        card = Path(a.card)
        text = (
            card.read_text().split(marker)[0].rstrip()
            if card.exists()
            else f"# Model card: `{card.stem}`"
        )
        card.write_text(
            f"{text}\n\n{marker}\n\n`ros2 run ocmpc_evaluation eval_correction "
            f"{' '.join(sys.argv[1:])}` "
            f"({result['windows']} held-out 10-push windows): mean centre error after 10 pushes "
            f"{without:.2f} px open loop, {with_c:.2f} px corrected on each intermediate image "
            f"({100 * with_c / without:.0f} %). Per push: `{out}`.\n"
        )
    print(
        f"eval_correction: 10-push centre error {without:.2f} px without C, {with_c:.2f} px with "
        "C "
        f"({100 * with_c / without:.0f} %); wrote {out} and {out.with_suffix('.png')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
