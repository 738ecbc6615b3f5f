"""`ros2 run ocmpc_training train_forward`: train the forward model on random-push videos.

Seeded, with a progress bar, periodic validation on held-out videos (every 20th video index),
atomic checkpoints (`<work>/checkpoint.*`, safetensors + JSON, `--resume` continues from them),
a loss-curve plot, and the final weights at `--out` (`<out>.safetensors` + `<out>.json`). CPU or
CUDA; under `torchrun --nproc_per_node K` each process trains on its own batches and gradients
are averaged (DDP).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from ocmpc_core.machine_info import machine
from ocmpc_core.push_dataset import DatasetError
from ocmpc_core.training_log import plot_history
from ocmpc_core.transition_data import VAL_EVERY_NTH_VIDEO, TransitionData, is_validation_video
from ocmpc_models.flow_model import FlowModel, FlowModelConfig
from ocmpc_models.forward_model import ForwardModel, ForwardModelConfig
from ocmpc_models.implicit_model import ImplicitForwardModel, ImplicitModelConfig
from ocmpc_models.weights_file import WeightsError

from .trainer import BOOKKEEPING, Trainer, TrainingTime, constant_then_cosine


def _batch_losses(model, batch: dict) -> dict:
    im, b = batch["images"], batch["b"]
    return model(im[:, 0], im[:, 1], b[:, 0], b[:, 1], batch["mask"], batch["actions"][:, 0])


LOSS_PANELS = [("total", "loss", True), ("location_rmse_px", "1-step location RMSE (px)", False)]


def model_class(config: ForwardModelConfig | ImplicitModelConfig | FlowModelConfig):
    if isinstance(config, FlowModelConfig):
        return FlowModel
    return ImplicitForwardModel if isinstance(config, ImplicitModelConfig) else ForwardModel


def train(
    config: ForwardModelConfig | ImplicitModelConfig,
    train_data: TransitionData,
    val_data: TransitionData,
    *,
    steps: int,
    batch: int,
    lr: float,
    device: str,
    work: Path,
    seed: int,
    resume: bool,
    val_every: int,
    progress: bool = True,
    rank: int = 0,
    world: int = 1,
    init: torch.nn.Module | None = None,
    decay_from: float | None = None,
) -> tuple[torch.nn.Module, list[dict]]:
    """Train one model of `config` (the one `Trainer` loop); returns the trained model and the
    loss history (train and val rows). `init`: a trained model of this config to start from
    (fine-tuning). `decay_from`: the lr stays constant for that share of the steps, then
    decays to zero on a cosine (None: constant throughout)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, rank])
    model = model_class(config)(config).to(device)
    if init is not None:
        model.load_state_dict(init.state_dict())
    val_rng = np.random.default_rng(12345)
    val_batches = [val_data.sample(val_rng, batch, 1, device) for _ in range(4)]

    def step_losses(net, rng):
        return _batch_losses(net, train_data.sample(rng, batch, 1, device))

    def validate(model) -> dict[str, float]:
        rows = [_batch_losses(model, vb) for vb in val_batches]
        return _with_rmse({k: float(np.mean([float(r[k]) for r in rows])) for k in rows[0]})

    trainer = Trainer("train_forward", steps, lr, val_every=val_every, work=work, resume=resume,
                      panels=LOSS_PANELS, progress=progress, rank=rank, world=world,
                      device=device,
                      schedule=None if decay_from is None else constant_then_cosine(decay_from))
    history = trainer.fit(model, step_losses, rng, validate, summarize=_with_rmse)
    return model, history


def _with_rmse(row: dict[str, float]) -> dict[str, float]:
    return {**row, "location_rmse_px": float(np.sqrt(row["location_px2"]))}


DYNAMICS_PANELS = [("feature", "feature error / true change", True),
                   ("null_change", "predicted change, pushes touching nothing", True)]


def _dynamics_stage(init: ImplicitForwardModel, train_data: TransitionData,
                    val_data: TransitionData, a: argparse.Namespace, device: str, work: Path
                    ) -> tuple[ImplicitForwardModel, list[dict]]:
    """`--dynamics-only`: the second stage; its last validation row also has the joint losses
    (recon, predicted image, inverse) the card reports, on the same batches as `train`'s."""
    from .implicit_dynamics import train_dynamics

    model, history = train_dynamics(init.to(device), train_data, val_data, steps=a.steps,
                                    batch=a.batch, lr=a.lr, seed=a.seed, val_every=a.val_every,
                                    device=device)
    val_rng = np.random.default_rng(12345)
    with torch.no_grad():
        rows = [_batch_losses(model, val_data.sample(val_rng, 64, 1, device)) for _ in range(4)]
    joint = {k: float(np.mean([float(r[k]) for r in rows])) for k in rows[0]}
    history[-1] = {**joint, **history[-1]}  # the stage's own feature error wins
    work.mkdir(parents=True, exist_ok=True)
    plot_history(history, work / "loss.png", DYNAMICS_PANELS)
    return model, history


def _made_from(stem: str) -> str:
    """What the weights at `stem` were trained on, from their JSON config."""
    try:
        t = json.loads(Path(stem).with_suffix(".json").read_text()).get("training", {})
    except (OSError, ValueError):
        return "training unknown"
    data = t.get("data")
    data = ", ".join(f"`{d}`" for d in data) if isinstance(data, list) else f"`{data}`"
    return (f"trained on {data}: {t.get('train_videos')} videos x {t.get('pushes_per_video')} "
            f"pushes, {t.get('steps')} steps")


def _command(argv: list[str]) -> str:
    """The arguments that make these weights: `--resume` only says a run went on from a
    checkpoint (the card counts the runs), the weights are those of one uninterrupted run."""
    return " ".join(x for x in argv if x != "--resume")


def write_model_card(
    out: Path,
    model: torch.nn.Module,
    history: list,
    train_data: TransitionData,
    val_data: TransitionData,
    a: argparse.Namespace,
    device: str,
    world: int,
    timing: TrainingTime,
) -> None:
    """`<out>.md`: how these weights were made (the evaluation section is added by eval_forward
    --card).
    """
    import shutil

    val = [h for h in history if h["split"] == "val"][-1]
    n_params = sum(p.numel() for p in model.parameters())
    shutil.copyfile(
        Path(a.work or Path("out/train") / out.name) / "loss.png",
        out.with_name(out.name + "_loss.png"),
    )
    if isinstance(model, FlowModel):
        what = ("Flow" + ("-GT" if model.config.weight_location > 0 else "") + " baseline: "
                f"{model.config.kernels} transformation kernels of {model.config.kernel_size} px "
                f"and compositing masks at {model.config.input_size} px (SNA/CDNA-style)"
                + (", trained to move the true centres too" if model.config.weight_location > 0
                   else ""))
    elif isinstance(model, ImplicitForwardModel) and (model.config.null_push_fraction > 0
                                                      or model.config.weight_inverse == 0):
        what = ("Imp-Plan baseline: one implicit feature for the whole frame"
                + (" (forward and inverse models and a pixel decoder trained jointly, with "
                   "pushes that touch nothing)" if model.config.weight_inverse > 0 else ""))
    elif isinstance(model, ImplicitForwardModel):
        what = ("Imp-Inv baseline: one implicit feature for the whole frame, forward and "
                "inverse models trained jointly")
    elif model.config.rounds:
        what = (
            "object-centric forward model, Interaction Network with "
            f"{model.config.rounds} message-passing round(s)"
        )
    else:
        what = "object-centric forward model, w/o IN ablation (no object-object edges)"
    lines = [
        f"# Model card: `{out.name}`",
        "",
        f"{what[0].upper() + what[1:]}; {n_params / 1e6:.2f} M parameters, safetensors + JSON "
        "config.",
        "",
        "## How it was made",
        "",
        f"- Command: `ros2 run ocmpc_training train_forward {_command(sys.argv[1:])}`"
        + (f" (part of `make {os.environ['OCMPC_MAKE_TARGET']}`)"
           if os.environ.get("OCMPC_MAKE_TARGET") else ""),
        *([f"- Initialised from `{a.init}` ({_made_from(a.init)}; its card says more), then "
           + ("its dynamics trained further" if a.dynamics_only else "fine-tuned")
           + " on the data below"] if a.init else []),
        f"- Data: {', '.join(f'`{d}`' for d in a.data)}: {train_data.videos} training videos x "
        f"{train_data.steps} pushes "
        f"({train_data.videos * train_data.steps} transitions), {val_data.videos} validation "
        "videos; "
        f"{train_data.image_size} px images, up to {train_data.mask.shape[1]} objects",
        f"- Training: {a.steps} steps, batch {a.batch}, Adam lr {a.lr}"
        + (f" (constant for {a.decay_from:.0%} of the steps, then a cosine to 0)"
           if a.decay_from is not None else "") + f", seed {a.seed}"
        + (" — the dynamics and the action embedding only, on features encoded once "
           "(cosine-decayed lr)" if a.dynamics_only else ""),
        f"- Wall time: {timing.note()} on {device} x{world} ({machine()})",
        "- Final validation: "
        + (
            f"designated-pixel location RMSE {np.sqrt(val['location_px2']):.2f} px (1 step), "
            f"moved-frame L1 {val['pred_image']:.4f}, expected distance "
            f"{val['expected_distance_px']:.2f} px" if a.model.startswith("flow") else
            ""
            if a.model.startswith("implicit")
            # the implicit model has no locations
            else f"location RMSE {np.sqrt(val['location_px2']):.2f} px (1 step), "
        )
        + ("" if a.model.startswith("flow") else
           f"recon L1 {val['recon']:.4f}, predicted-image L1 {val['pred_image']:.4f}, feature "
           + (f"error relative to the true change {val['feature']:.3f}"
              if getattr(model.config, "relative_feature_loss", False)
              else f"MSE {val['feature']:.4g}"))
        + (f", inverse MSE {val['inverse']:.4f} (normalised pixels)" if "inverse" in val else ""),
        f"- Loss curves: `{out.name}_loss.png`",
        "",
    ]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, nargs="+",
                    help="collection folder(s) of push_dataset shards: sim, recorded, imported "
                    "(several are mixed; longer videos are cut to the shortest's length)")
    ap.add_argument("--init", default=None,
                    help="weights stem to start from (fine-tuning), e.g. models/forward_in; its "
                    "architecture is used and --rounds/--encoder-width/--feature-dim ignored")
    ap.add_argument(
        "--val-data",
        default=None,
        help=f"validation collection (default: every {VAL_EVERY_NTH_VIDEO}th video of --data)",
    )
    ap.add_argument(
        "--out",
        required=True,
        help="weights stem, e.g. models/forward_l12 -> .safetensors + .json",
    )
    ap.add_argument(
        "--work", default=None, help="checkpoints and plots (default: out/train/<name of --out>)"
    )
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:k]")
    ap.add_argument("--val-every", type=int, default=500)
    ap.add_argument(
        "--max-videos", type=int, default=None, help="use at most this many training videos"
    )
    ap.add_argument("--resume", action="store_true", help="continue from the checkpoint in --work")
    ap.add_argument("--decay-from", type=float, default=None, metavar="FRACTION",
                    help="keep the lr for this share of the steps, then decay it to zero on a "
                    "cosine (default: constant lr, as the small models were trained)")
    ap.add_argument("--dynamics-only", action="store_true",
                    help="implicit models with --init: train only the dynamics (and the action "
                    "embedding), on features encoded once (ocmpc_planner/implicit_dynamics.py)")
    ap.add_argument("--null-clearance", type=float, default=None,
                    help="implicit models: how far (share of the image side) a push that touches "
                    "nothing passes off every object centre (default: the model's / 0.2)")
    ap.add_argument(
        "--model",
        choices=("object", "implicit", "implicit_inverse", "flow", "flow_gt"),
        default="object",
        help="object: the paper's model; implicit: the Imp-Plan baseline (one feature for the "
        "frame: forward and inverse models, decoder, pushes that touch nothing); "
        "implicit_inverse: the Imp-Inv baseline (the same without the pushes that touch "
        "nothing); flow / flow_gt: the Flow baselines "
        "(flow_gt also learns to move the true centres)",
    )
    ap.add_argument(
        "--rounds", type=int, default=1, help="object-object message passing rounds (0 = w/o IN)"
    )
    ap.add_argument("--encoder-width", type=int, default=16)
    ap.add_argument("--feature-dim", type=int, default=32)
    ap.add_argument(
        "--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)"
    )
    a = ap.parse_args(argv)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    device = a.device
    if device.startswith("cuda") and not torch.cuda.is_available():
        print(
            "train_forward: --device cuda asked for but torch sees no CUDA device", file=sys.stderr
        )
        return 2
    if world > 1:
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if device.startswith("cuda"):
            device = f"cuda:{local}"
            torch.cuda.set_device(local)
        torch.distributed.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    if a.threads:
        torch.set_num_threads(a.threads)
    out = Path(a.out)
    work = Path(a.work) if a.work else Path("out/train") / out.name
    if a.model == "object":
        config = replace(
            ForwardModelConfig(),
            rounds=a.rounds,
            encoder_width=a.encoder_width,
            feature_dim=a.feature_dim,
        )
    elif a.model.startswith("flow"):
        config = replace(FlowModelConfig(), weight_location=0.01 if a.model == "flow_gt" else 0.0)
    else:
        # Imp-Plan: the paper's "variant of Imp-Inv" (inverse head too) plus the decoder, and
        # pushes that touch nothing, which its CEM (over the whole table) proposes
        config = replace(ImplicitModelConfig(), encoder_width=a.encoder_width, weight_inverse=1.0,
                         null_push_fraction=0.25 if a.model == "implicit" else 0.0)
    try:
        init = None
        if a.init:
            init = model_class(config).load(a.init, device)
            config = init.config
        if a.null_clearance is not None and isinstance(config, ImplicitModelConfig):
            config = replace(config, null_clearance=a.null_clearance)
            if init is not None:
                init.config = config
        t0 = time.perf_counter()
        if a.val_data:
            train_data = TransitionData.load(a.data, max_videos=a.max_videos, progress=rank == 0)
            val_data = TransitionData.load(a.val_data)
        else:
            train_data = TransitionData.load(
                a.data,
                keep=lambda v: not is_validation_video(v),
                max_videos=a.max_videos,
                progress=rank == 0,
            )
            try:
                val_data = TransitionData.load(a.data, keep=is_validation_video)
            except DatasetError as exc:
                raise DatasetError(
                    f"{a.data}: no validation videos (every {VAL_EVERY_NTH_VIDEO}th index); "
                    "collect more videos or pass --val-data"
                ) from exc
        if init is not None and config.image_size != train_data.image_size:
            raise DatasetError(f"--init {a.init} works on {config.image_size} px images, the data "
                               f"has {train_data.image_size} px")
        config = replace(config, image_size=train_data.image_size)
        if rank == 0:
            print(
                f"train_forward: {train_data.videos} train / {val_data.videos} val videos x "
                f"{train_data.steps} "
                f"pushes, loaded in {time.perf_counter() - t0:.0f} s{train_data.memory_note()}; "
                f"config {asdict(config)}",
                file=sys.stderr,
            )
        t0 = time.perf_counter()
        if a.dynamics_only:
            if not isinstance(init, ImplicitForwardModel):
                raise DatasetError("--dynamics-only trains an implicit model's dynamics: give "
                                   "--model implicit or implicit_inverse and --init")
            model, history = _dynamics_stage(init, train_data, val_data, a, device, work)
        else:
            model, history = train(config, train_data, val_data, steps=a.steps, batch=a.batch,
                                   lr=a.lr, device=device, work=work, seed=a.seed,
                                   resume=a.resume, val_every=a.val_every, rank=rank,
                                   world=world, init=init, decay_from=a.decay_from)
    except (DatasetError, WeightsError) as exc:
        print(f"train_forward: {exc}", file=sys.stderr)
        return 2
    timing = TrainingTime.of(history).or_this_run(time.perf_counter() - t0)
    if rank == 0:
        val = [h for h in history if h["split"] == "val"][-1]
        model.save(
            out,
            training={
                "data": [str(d) for d in a.data],
                "init": a.init,
                "train_videos": train_data.videos,
                "val_videos": val_data.videos,
                "pushes_per_video": train_data.steps,
                "steps": a.steps,
                "batch": a.batch,
                "lr": a.lr,
                "decay_from": a.decay_from,
                "seed": a.seed,
                "device": device,
                "world_size": world,
                "wall_time_s": round(timing.wall_s, 1),
                "runs": timing.runs,
                "peak_rss_gb": timing.peak_rss_gb,
                "final_val": {k: round(v, 5) for k, v in val.items() if k not in BOOKKEEPING},
            },
        )
        plot_history(history, work / "loss.png", LOSS_PANELS)
        write_model_card(out, model, history, train_data, val_data, a, device, world, timing)
        print(
            f"train_forward: wrote {out}.safetensors/.json/.md in {timing.wall_s:.0f} s; val loss "
            f"{val['total']:.4f}, "
            f"location RMSE {np.sqrt(val['location_px2']):.2f} px; curve {work / 'loss.png'}"
        )
    if world > 1:
        torch.distributed.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
