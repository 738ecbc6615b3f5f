"""`ros2 run ocmpc_training train_correction`: train the correction model C on collected videos.

Pairs (first frame of a video, a later frame of it) with the true centres; each step jitters the
true centres of the later frame and regresses the way back. Progress bar, validation on held-out
videos (every 20th video index, or --val-data) reporting the jittered error before and after
correction, a loss-curve plot, the weights at --out (.safetensors + .json) and a model card (.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from ocmpc_core.machine_info import machine
from ocmpc_core.push_dataset import DatasetError
from ocmpc_core.training_log import plot_history
from ocmpc_core.transition_data import TransitionData, is_validation_video
from ocmpc_models.correction_model import CorrectionConfig, CorrectionModel
from ocmpc_models.weights_file import WeightsError

from .trainer import Trainer, TrainingTime

PANELS = [("rmse_px", "offset RMSE (px)", True),
          ("error_after_px", "val error after C (px)", False)]


@torch.no_grad()
def jitter_errors(
    model: CorrectionModel,
    data: TransitionData,
    batches: int = 8,
    batch: int = 64,
    seed: int = 123,
) -> tuple[float, float]:
    """Mean centre error (px) of jittered locations before and after correction, on `data`."""
    model.eval()
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    before, after = [], []
    for _ in range(batches):
        p = data.sample_pairs(rng, batch)
        r = model.config.max_jitter_px * torch.sqrt(torch.rand(p["b"].shape[:2], generator=gen))
        a = 2 * np.pi * torch.rand(p["b"].shape[:2], generator=gen)
        start = p["b"] + torch.stack([r * torch.cos(a), r * torch.sin(a)], -1)
        fixed = model.correct(
            model.templates(p["first_images"], p["first_b"]), p["images"], start, p["mask"]
        )
        m = p["mask"]
        before.append(torch.linalg.norm(start - p["b"], dim=-1)[m].numpy())
        after.append(torch.linalg.norm(fixed - p["b"], dim=-1)[m].numpy())
    return float(np.concatenate(before).mean()), float(np.concatenate(after).mean())


def train(
    config: CorrectionConfig,
    train_data: TransitionData,
    val_data: TransitionData,
    *,
    steps: int,
    batch: int,
    lr: float,
    seed: int,
    val_every: int,
    device: str = "cpu",
    progress: bool = True,
    init: CorrectionModel | None = None,
    work: Path | None = None,
    resume: bool = False,
) -> tuple[CorrectionModel, list[dict]]:
    """Train a correction model (the one `Trainer` loop): each step jitters tracked locations and
    learns to pull them back; validation measures the error before and after on held-out
    videos. `work`: checkpoints and the loss plot (with `resume`, continue from them)."""
    torch.manual_seed(seed)
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    model = CorrectionModel(config).to(device)
    if init is not None:  # fine-tuning
        model.load_state_dict(init.state_dict())

    def step_losses(net, rng):
        p = train_data.sample_pairs(rng, batch, device)
        return {"total": net(p["first_images"], p["first_b"], p["images"], p["b"], p["mask"],
                             gen)}

    def validate(model) -> dict[str, float]:
        before, after = jitter_errors(model, val_data)
        return {"error_before_px": before, "error_after_px": after}

    history = Trainer("train_correction", steps, lr, val_every=val_every, work=work,
                      resume=resume, panels=PANELS if work is not None else None,
                      progress=progress, device=device).fit(
        model, step_losses, rng, validate,
        summarize=lambda m: {"rmse_px": float(np.sqrt(m["total"]))})
    return model, history


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, nargs="+",
                    help="collection folder(s): sim, recorded, imported (mixed)")
    ap.add_argument("--init", default=None,
                    help="weights stem to start from (fine-tuning), e.g. models/correction")
    ap.add_argument("--val-data", default=None)
    ap.add_argument("--out", required=True, help="weights stem, e.g. models/correction")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=16)
    ap.add_argument("--val-every", type=int, default=500)
    ap.add_argument("--max-videos", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--work", default=None,
                    help="checkpoints and plots (default: out/train/<name of --out>)")
    ap.add_argument("--resume", action="store_true", help="continue from the checkpoint in --work")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    try:
        if a.val_data:
            train_data = TransitionData.load(a.data, max_videos=a.max_videos)
            val_data = TransitionData.load(a.val_data)
        else:
            train_data = TransitionData.load(
                a.data, keep=lambda v: not is_validation_video(v), max_videos=a.max_videos
            )
            val_data = TransitionData.load(a.data, keep=is_validation_video)
    except DatasetError as exc:
        print(f"train_correction: {exc}", file=sys.stderr)
        return 2
    init = None
    if a.init:
        try:
            init = CorrectionModel.load(a.init, a.device)
        except WeightsError as exc:
            print(f"train_correction: {exc}", file=sys.stderr)
            return 2
        if init.config.image_size != train_data.image_size:
            print(f"train_correction: --init {a.init} works on {init.config.image_size} px "
                  f"images, the data has {train_data.image_size} px", file=sys.stderr)
            return 2
    config = init.config if init else replace(CorrectionConfig(),
                                              image_size=train_data.image_size, width=a.width)
    t0 = time.perf_counter()
    model, history = train(
        config,
        train_data,
        val_data,
        steps=a.steps,
        batch=a.batch,
        lr=a.lr,
        seed=a.seed,
        val_every=a.val_every,
        device=a.device,
        init=init,
        work=Path(a.work) if a.work else Path("out/train") / Path(a.out).name,
        resume=a.resume,
    )
    timing = TrainingTime.of(history).or_this_run(time.perf_counter() - t0)
    out = Path(a.out)
    val = [h for h in history if h["split"] == "val"][-1]
    model.save(
        out,
        training={
            "data": a.data,
            "init": a.init,
            "train_videos": train_data.videos,
            "steps": a.steps,
            "batch": a.batch,
            "lr": a.lr,
            "seed": a.seed,
            "wall_time_s": round(timing.wall_s, 1),
            "runs": timing.runs,
            "val_error_before_px": round(val["error_before_px"], 3),
            "val_error_after_px": round(val["error_after_px"], 3),
        },
    )
    plot_history(history, out.with_name(out.name + "_loss.png"), PANELS)
    n_params = sum(p.numel() for p in model.parameters())
    out.with_suffix(".md").write_text(
        "\n".join(
            [
                f"# Model card: `{out.name}`",
                "",
                "Correction model C (ResNet-18-topology over [first-frame crop, current crop], "
                f"width {config.width}); "
                f"{n_params / 1e6:.2f} M parameters, safetensors + JSON config.",
                "",
                "## How it was made",
                "",
                "- Command: `ros2 run ocmpc_training train_correction "
                f"{' '.join(sys.argv[1:])}`",
                *([f"- Initialised from `{a.init}` (fine-tuned)"] if a.init else []),
                f"- Data: {', '.join(f'`{d}`' for d in a.data)}: {train_data.videos} training "
                "videos x "
                f"{train_data.steps + 1} frames, "
                f"{val_data.videos} validation videos; jitters uniform in a "
                f"{config.max_jitter_px:.0f} px disc",
                f"- Training: {a.steps} steps, batch {a.batch}, Adam lr {a.lr}, seed {a.seed}",
                f"- Wall time: {timing.note()} on {a.device} ({machine()})",
                f"- Held-out jittered centres: mean error {val['error_before_px']:.2f} px before, "
                f"{val['error_after_px']:.2f} px after correction ({config.iterations} passes)",
                f"- Curves: `{out.name}_loss.png`",
                "",
            ]
        )
        + "\n"
    )
    print(
        f"train_correction: wrote {out}.safetensors/.json/.md in {timing.wall_s:.0f} s; "
        "held-out jitter error "
        f"{val['error_before_px']:.2f} -> {val['error_after_px']:.2f} px"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
