"""The one training loop every model family runs through (forward models and baselines, the
implicit dynamics stage, the correction model, the U-Net segmenter).

Each family says only what is its own: the loss of one step (`step_losses`: a dict of scalar
tensors, "total" is minimised; it draws its batch from the generator it is given), how it is
validated (`validate`), and how a row of running means reads (`summarize`). The loop owns the
rest: Adam (optionally scheduled), a progress bar, train rows of running means every `log_every`
steps, validation every `val_every` steps and at the end, atomic checkpoints in `work` after each
validation (weights + optimizer tensors as safetensors, the step, history and sampling state as
JSON) and `resume` from them, DistributedDataParallel when `world` > 1, the loss plot. Nothing is
pickled. Every history row also says how long training has run (`wall_s`, summed over resumed
runs), in which run (`run`: 1, then 2 after the first resume, ...) and the process's peak
resident memory so far (`peak_rss_gb`), so a model card can report a training split across
sessions honestly.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ocmpc_core.training_log import plot_history
from ocmpc_models.weights_file import load_weights, save_weights

StepLosses = Callable[[torch.nn.Module, np.random.Generator], dict[str, torch.Tensor]]


def _optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict, dict]:
    sd = opt.state_dict()
    tensors = {
        f"state.{i}.{k}": v
        for i, st in sd["state"].items()
        for k, v in st.items()
        if isinstance(v, torch.Tensor)
    }
    return tensors, {"param_groups": sd["param_groups"]}


def _restore_optimizer(opt: torch.optim.Optimizer, stem: Path) -> None:
    meta = json.loads(stem.with_suffix(".json").read_text())
    tensors = load_weights(stem, {k: tuple(s) for k, s in meta["shapes"].items()})
    state: dict = {}
    for key, value in tensors.items():
        _, i, name = key.split(".", 2)
        state.setdefault(int(i), {})[name] = value
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def save_checkpoint(
    work: Path, model: torch.nn.Module, opt, step: int, history: list, rng_state: dict
) -> None:
    """The model (its own weights file), the optimizer's tensors and the JSON state, the state
    file last and atomically: a checkpoint is whole or absent."""
    model.save(work / "checkpoint_model", training={"step": step})
    tensors, groups = _optimizer_tensors(opt)
    save_weights(
        work / "checkpoint_optim",
        tensors,
        {"kind": "adam_state", **groups, "shapes": {k: list(v.shape) for k, v in tensors.items()}},
    )
    tmp = work / "checkpoint_state.json.partial"
    tmp.write_text(json.dumps({"step": step, "history": history, "rng": rng_state}))
    os.replace(tmp, work / "checkpoint_state.json")


BOOKKEEPING = ("split", "step", "wall_s", "run", "peak_rss_gb")  # history keys that are no loss


def _postfix(row: dict) -> dict[str, str]:
    return {k: f"{v:.3f}" for k, v in row.items()
            if k not in BOOKKEEPING and isinstance(v, float)}


@dataclass(frozen=True)
class TrainingTime:
    """What a history says about how a training ran: over every resumed run."""
    wall_s: float  # training time summed over the runs (loading the data not counted)
    runs: int  # 1, or how many runs it took (resumed from checkpoints)
    peak_rss_gb: float  # the largest peak resident memory of any run

    @classmethod
    def of(cls, history: list[dict]) -> "TrainingTime":
        rows = [h for h in history if "wall_s" in h]
        if not rows:
            return cls(0.0, 1, 0.0)
        return cls(rows[-1]["wall_s"], rows[-1]["run"], max(h["peak_rss_gb"] for h in rows))

    def note(self) -> str:
        """e.g. '143.2 min (2 runs, resumed from checkpoints), peak memory 4.1 GB'."""
        runs = f" ({self.runs} runs, resumed from checkpoints)" if self.runs > 1 else ""
        return f"{self.wall_s / 60:.1f} min{runs}, peak memory {self.peak_rss_gb:.1f} GB"

    def or_this_run(self, run_s: float) -> "TrainingTime":
        """Itself, or this run's own time and peak memory where the history holds no timed rows
        (a run with nothing left to train, a history from before the rows were timed)."""
        return self if self.wall_s else TrainingTime(run_s, self.runs, peak_rss_gb())


def constant_then_cosine(decay_from: float) -> Callable[[torch.optim.Optimizer, int], object]:
    """A schedule for `Trainer`: the lr as given for the first `decay_from` share of the steps,
    then a cosine to zero at the last step. Until the decay starts it equals no schedule, so a
    constant-lr run resumed with it before that point is the same as one run with it."""
    if not 0.0 <= decay_from < 1.0:
        raise ValueError(f"decay_from must be in [0, 1), got {decay_from}")

    def schedule(opt: torch.optim.Optimizer, steps: int):
        start = decay_from * steps

        def factor(step: int) -> float:
            if step < start:
                return 1.0
            return 0.5 * (1.0 + math.cos(math.pi * min(1.0, (step - start) / (steps - start))))

        return torch.optim.lr_scheduler.LambdaLR(opt, factor)

    return schedule


def peak_rss_gb() -> float:
    """This process's peak resident memory so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


@dataclass
class Trainer:
    name: str  # the progress bar's label
    steps: int
    lr: float
    val_every: int = 500
    log_every: int = 50
    work: Path | None = None  # checkpoints and the loss plot (None: neither)
    resume: bool = False
    panels: list[tuple[str, str, bool]] | None = None  # the loss plot's (key, title, log)
    progress: bool = True
    rank: int = 0
    world: int = 1
    device: str = "cpu"
    # e.g. cosine decay: a function of (optimizer, steps) giving an LR scheduler stepped each step
    schedule: Callable[[torch.optim.Optimizer, int], object] | None = None

    def fit(self, model: torch.nn.Module, step_losses: StepLosses, rng: np.random.Generator,
            validate: Callable[[torch.nn.Module], dict[str, float]] | None = None,
            summarize: Callable[[dict[str, float]], dict[str, float]] = dict,
            params: Iterable[torch.nn.Parameter] | None = None) -> list[dict]:
        """Train `model` in place; returns the history (train and val rows)."""
        opt = torch.optim.Adam(model.parameters() if params is None else params, lr=self.lr)
        sched = self.schedule(opt, max(self.steps, 1)) if self.schedule else None
        start, history, prior_wall_s, run = 0, [], 0.0, 1
        t_start = time.perf_counter()
        if self.work is not None:
            self.work.mkdir(parents=True, exist_ok=True)
        state_file = self.work / "checkpoint_state.json" if self.work is not None else None
        if self.resume and state_file is not None and state_file.exists():
            state = json.loads(state_file.read_text())
            model.load_state_dict(
                type(model).load(self.work / "checkpoint_model", self.device).state_dict())
            _restore_optimizer(opt, self.work / "checkpoint_optim")
            start, history = state["step"], state["history"]
            if history:  # checkpoints from before the bookkeeping rows have no wall time
                prior_wall_s = history[-1].get("wall_s", 0.0)
                run = history[-1].get("run", 1) + 1
            rng.bit_generator.state = state["rng"]
            for _ in range(start if sched is not None else 0):
                sched.step()
        net = model
        if self.world > 1:
            net = torch.nn.parallel.DistributedDataParallel(
                model, device_ids=[torch.device(self.device).index]
                if self.device.startswith("cuda") else None)
        from tqdm import tqdm

        bar = tqdm(total=self.steps, initial=start, desc=self.name, unit="step",
                   disable=not self.progress or self.rank != 0, file=sys.stderr)
        running: dict[str, float] = {}
        count = 0
        def bookkeeping() -> dict:
            return {"wall_s": round(prior_wall_s + time.perf_counter() - t_start, 1), "run": run,
                    "peak_rss_gb": round(peak_rss_gb(), 3)}

        for step in range(start + 1, self.steps + 1):
            model.train()
            losses = step_losses(net, rng)
            opt.zero_grad(set_to_none=True)
            losses["total"].backward()
            opt.step()
            if sched is not None:
                sched.step()
            for k, v in losses.items():
                running[k] = running.get(k, 0.0) + float(v.detach())
            count += 1
            bar.update(1)
            if step % self.log_every == 0 or step == self.steps:
                history.append({"split": "train", "step": step,
                                **summarize({k: v / count for k, v in running.items()}),
                                **bookkeeping()})
                bar.set_postfix(_postfix(history[-1]))
                running, count = {}, 0
            if validate is not None and (step % self.val_every == 0 or step == self.steps):
                model.eval()
                with torch.no_grad():
                    history.append({"split": "val", "step": step, **validate(model),
                                    **bookkeeping()})
                if self.rank == 0 and self.work is not None:
                    save_checkpoint(self.work, model, opt, step, history,
                                    rng.bit_generator.state)
                    if self.panels:
                        plot_history(history, self.work / "loss.png", self.panels)
        bar.close()
        model.eval()
        return history
