"""A second training stage for the implicit baselines' dynamics P(g, a), on features encoded once.

The joint run (`train_forward --model implicit`) shapes the encoder, decoder and inverse head at
batch 64, where each step costs the encoder and decoder on both frames; the dynamics is still far
from done when the pixels are (docs/imp_plan.md). This stage keeps the rest as it is, encodes every
frame once, and trains the action embedding and the dynamics alone for many cheap steps: the
feature term relative to the true change, with the model's share of pushes that touch nothing
(`null_push_fraction`, `null_clearance`: for those the next feature is the current one). No rclpy.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_core.transition_data import TransitionData
from ocmpc_models.implicit_model import ImplicitForwardModel

from .trainer import Trainer


@torch.no_grad()
def encode_frames(model: ImplicitForwardModel, data: TransitionData, device: str = "cpu",
                  progress: bool = True) -> torch.Tensor:
    """(V, T+1, D) the feature of every frame of every video."""
    from tqdm import tqdm

    model.eval()
    out = []
    for v in tqdm(range(data.videos), desc="encode frames", unit="video",
                  disable=not progress, file=sys.stderr):
        out.append(model.encode(rgb_to_tensor(data.images[v], device)).cpu())
    return torch.stack(out)


class _Transitions:
    """Every (g^t, a, g^t+1, b^t) of a collection whose frames show every object."""

    def __init__(self, model: ImplicitForwardModel, data: TransitionData, device: str,
                 progress: bool) -> None:
        feats = encode_frames(model, data, device, progress)
        seen = data.seen()
        keep = seen[:, :-1] & seen[:, 1:]
        self.g0 = feats[:, :-1][torch.from_numpy(keep)]
        self.g1 = feats[:, 1:][torch.from_numpy(keep)]
        self.action = torch.from_numpy(data.actions_px[keep]).float()
        self.b = torch.from_numpy(np.nan_to_num(data.centres_px[:, :-1][keep])).float()
        self.mask = torch.from_numpy(np.repeat(data.mask[:, None], data.steps, 1)[keep])
        self.scale = float(((self.g1 - self.g0) ** 2).sum(-1).mean())  # E||g^t+1 - g^t||^2

    def __len__(self) -> int:
        return len(self.g0)


def train_dynamics(model: ImplicitForwardModel, train_data: TransitionData,
                   val_data: TransitionData, *, steps: int, batch: int = 256, lr: float = 1e-3,
                   seed: int = 0, val_every: int = 500, device: str = "cpu",
                   progress: bool = True) -> tuple[ImplicitForwardModel, list[dict]]:
    """Train `model`'s action embedding and dynamics in place (cosine-decayed Adam); returns it
    and the history: rows with `feature` (error relative to the true change) and, on validation,
    `null_change` (the predicted change under pushes that touch nothing, relative to the true
    change of the collected ones: 0 is right)."""
    c = model.config
    torch.manual_seed(seed)
    tr = _Transitions(model, train_data, device, progress)
    va = _Transitions(model, val_data, device, progress)
    params = [*model.action_embedding.parameters(), *model.dynamics.parameters()]
    null_val, found_val = model.null_pushes(va.b, va.mask, va.action)
    g_null = va.g0[found_val]
    null_val = null_val[found_val]

    def step_losses(net, rng):  # torch's generator draws the batch (seeded above)
        i = torch.randint(0, len(tr), (batch,))
        g0, g1, action = tr.g0[i].to(device), tr.g1[i].to(device), tr.action[i].to(device)
        if c.null_push_fraction > 0:
            action, null = net.mix_in_null_pushes(tr.b[i].to(device), tr.mask[i].to(device),
                                                  action)
            g1 = torch.where(null[:, None], g0, g1)
        return {"total": net.relative_feature_error(g0, action, g1, tr.scale)}

    def validate(model) -> dict[str, float]:
        g0 = va.g0.to(device)
        feature = model.relative_feature_error(g0, va.action.to(device), va.g1.to(device),
                                               va.scale)
        gn = g_null.to(device)
        null_change = ((model.step(gn, null_val.to(device)) - gn) ** 2).sum(-1).mean()
        return {"feature": float(feature), "null_change": float(null_change) / va.scale}

    trainer = Trainer("train dynamics", steps, lr, val_every=val_every, progress=progress,
                      device=device, schedule=torch.optim.lr_scheduler.CosineAnnealingLR)
    history = trainer.fit(model, step_losses, np.random.default_rng(seed), validate,
                          summarize=lambda m: {"feature": m["total"]}, params=params)
    return model.eval(), history
