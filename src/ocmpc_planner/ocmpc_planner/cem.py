"""Cross-entropy-method planning over push sequences (paper section 3.3), model-agnostic and pure
torch.

An action is a push: start (x, y) on the table plus a displacement (dx, dy) with |d| <= the
envelope's maximum length — the same parametrisation the training data uses. S sequences of H
actions are drawn from a per-step Gaussian, clipped into the push envelope, scored in one batch
by `cost_fn`, and the Gaussian is refit on the K best, tau times. The first iteration centres
starts near the objects when `anchors` are given. `warm_start` shifts the previous solution by
one step for the next replan. Every iteration's samples, costs and elites are kept for plotting
(paper Fig. 8).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from ocmpc_core.push_envelope import PushEnvelope


@dataclass(frozen=True)
class CEMConfig:
    samples: int = 200
    elites: int = 10
    iterations: int = 3
    horizon: int = 5
    start_std_m: float = 0.04  # first-iteration spread of starts around the anchors
    min_std: float = 1e-3  # keeps the refit Gaussian from collapsing to a point
    # on a warm start, this share of the first samples is drawn around the anchors
    fresh_fraction: float = 0.5
    # this share of the samples drawn around the anchors are chains: each push after the first
    # starts where the one before it ended and turns its direction a little, so the finger keeps
    # pushing what it pushed (a stroke longer than one push, or an object driven into another);
    # independent starts around the objects' current centres rarely meet an object again once
    # the first push has moved it
    chain_fraction: float = 0.5
    chain_turn_rad: float = 0.3  # std of the turn between a chain's pushes

    def __post_init__(self) -> None:
        if not 1 <= self.elites <= self.samples:
            raise ValueError(f"need 1 <= elites <= samples, got {self.elites} and {self.samples}")
        if not (0.0 <= self.chain_fraction <= 1.0 and 0.0 <= self.fresh_fraction <= 1.0):
            raise ValueError("fresh_fraction and chain_fraction must be within [0, 1], got "
                             f"{self.fresh_fraction} and {self.chain_fraction}")
        if self.iterations < 1 or self.horizon < 1:
            raise ValueError("iterations and horizon must be >= 1")


@dataclass
class CEMResult:
    actions: np.ndarray  # (H, 2, 2) metres [start, end] per push, best sequence found
    cost: float
    mean: np.ndarray  # (H, 4) final Gaussian mean (start xy, displacement) for warm starts
    history: list[dict] = field(
        default_factory=list
    )  # per iteration: samples (S,H,2,2), costs (S,), elites (K,)


def to_pushes(params: torch.Tensor, envelope: PushEnvelope) -> torch.Tensor:
    """(..., 4) [sx, sy, dx, dy] -> (..., 2, 2) [start, end], clipped into the envelope."""
    lo = torch.tensor([envelope.x_min, envelope.y_min], dtype=params.dtype)
    hi = torch.tensor([envelope.x_max, envelope.y_max], dtype=params.dtype)
    start = torch.max(torch.min(params[..., :2], hi), lo)
    d = params[..., 2:]
    length = torch.linalg.norm(d, dim=-1, keepdim=True).clamp(min=1e-12)
    d = d * torch.clamp(envelope.max_length_m * (1 - 1e-6) / length, max=1.0)
    end = torch.max(torch.min(start + d, hi), lo)
    return torch.stack([start, end], dim=-2)


def chain(first: torch.Tensor, turns: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """Push sequences that continue a first push: (C, 4) [sx, sy, dx, dy], (C, H-1) turns (rad)
    and (C, H-1) lengths (m) -> (C, H, 4), each push starting where the one before it ended."""
    angle = torch.atan2(first[:, 3], first[:, 2])[:, None] + torch.cumsum(turns, 1)
    d = torch.stack([torch.cos(angle), torch.sin(angle)], -1) * lengths[..., None]
    d = torch.cat([first[:, None, 2:], d], 1)  # (C, H, 2)
    starts = first[:, None, :2] + torch.cumsum(d, 1) - d
    return torch.cat([starts, d], -1)


class CrossEntropyPlanner:
    """`cost_fn((S, H, 2, 2) pushes in metres) -> (S,)` scores sequences; lower is better."""

    def __init__(
        self, envelope: PushEnvelope, config: CEMConfig | None = None, seed: int = 0
    ) -> None:
        self.envelope = envelope
        self.config = config or CEMConfig()
        self.generator = torch.Generator().manual_seed(seed)

    def initial_mean(self, anchors: np.ndarray | None = None) -> np.ndarray:
        H = self.config.horizon
        centre = (
            self.envelope.centre
            if anchors is None or len(anchors) == 0
            else np.mean(anchors, axis=0)
        )
        return np.tile(np.array([*centre, 0.0, 0.0]), (H, 1))

    def _chains(self, first: torch.Tensor) -> torch.Tensor:
        """(C, 4) first pushes -> (C, H, 4) chains: full-length pushes, small turns."""
        c, g = self.config, self.generator
        n, steps = len(first), c.horizon - 1
        first = first.clone()
        length = torch.linalg.norm(first[:, 2:], dim=1, keepdim=True).clamp(min=1e-9)
        first[:, 2:] *= self.envelope.max_length_m / length
        turns = c.chain_turn_rad * torch.randn(n, steps, generator=g, dtype=torch.float64)
        lengths = torch.full((n, steps), self.envelope.max_length_m, dtype=torch.float64)
        return chain(first, turns, lengths)

    def warm_start(self, previous: CEMResult) -> np.ndarray:
        """The previous mean without its executed first step, the last step repeated at the end."""
        return np.concatenate([previous.mean[1:], previous.mean[-1:]], axis=0)

    @torch.no_grad()
    def plan(
        self,
        cost_fn: Callable[[torch.Tensor], torch.Tensor],
        anchors: np.ndarray | None = None,
        mean: np.ndarray | None = None,
        repair: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> CEMResult:
        """`repair((S, H, 2, 2) pushes) -> pushes`, if given, moves each sample into a feasible
        set before it is scored (the refit sees the repaired pushes: what would be executed)."""
        c, env = self.config, self.envelope
        g = self.generator
        H, S, K = c.horizon, c.samples, c.elites
        mu = torch.as_tensor(
            self.initial_mean(anchors) if mean is None else mean, dtype=torch.float64
        )
        if mu.shape != (H, 4):
            raise ValueError(f"mean must be ({H}, 4), got {tuple(mu.shape)}")
        half = env.max_length_m / 2
        std = torch.tensor([[c.start_std_m, c.start_std_m, half, half]] * H, dtype=torch.float64)
        if mean is None:  # wide over the table if nothing is known
            std[:, :2] = (
                c.start_std_m
                if anchors is not None and len(anchors)
                else max(env.x_max - env.x_min, env.y_max - env.y_min) / 4
            )
        history: list[dict] = []
        best_cost, best = float("inf"), None
        for it in range(c.iterations):
            params = mu + std * torch.randn(S, H, 4, generator=g, dtype=torch.float64)
            if it == 0 and anchors is not None and len(anchors):
                # cold: every sample around the objects; warm: a share, so a poor previous plan can
                # be left
                fresh = S if mean is None else int(round(c.fresh_fraction * S))
                pick = torch.randint(len(anchors), (fresh, H), generator=g)
                anchor = torch.as_tensor(np.asarray(anchors, dtype=np.float64))[pick]
                params[S - fresh :, :, :2] = anchor + c.start_std_m * torch.randn(
                    fresh, H, 2, generator=g, dtype=torch.float64
                )
                if mean is not None:
                    params[S - fresh :, :, 2:] = half * torch.randn(
                        fresh, H, 2, generator=g, dtype=torch.float64
                    )
                chains = int(round(c.chain_fraction * fresh))
                if chains and H > 1:
                    params[S - chains :] = self._chains(params[S - chains :, 0])
            pushes = to_pushes(params, env)
            if repair is not None:
                pushes = repair(pushes)
            params = torch.cat(
                [pushes[..., 0, :], pushes[..., 1, :] - pushes[..., 0, :]], -1
            )  # what was executed
            costs = torch.as_tensor(cost_fn(pushes.float()), dtype=torch.float64).reshape(S)
            costs = torch.where(torch.isfinite(costs), costs, torch.full_like(costs, float("inf")))
            elite = torch.topk(-costs, K).indices
            if float(costs[elite[0]]) < best_cost:
                best_cost, best = float(costs[elite[0]]), pushes[elite[0]].clone()
            mu = params[elite].mean(0)
            std = params[elite].std(0, unbiased=False).clamp(min=c.min_std)
            history.append(
                {"samples": pushes.numpy(), "costs": costs.numpy(), "elites": elite.numpy()}
            )
        if best is None:
            raise RuntimeError("every sampled push sequence had a non-finite cost")
        return CEMResult(best.numpy(), best_cost, mu.numpy(), history)
