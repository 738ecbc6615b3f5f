"""The paper's analytic baseline dynamics: a pushed object moves with the gripper, nothing else
moves.

An object counts as pushed when the finger's straight stroke comes within `contact_radius_px` of
its centre; it then moves by the gripper's displacement from that first contact point to the
stroke's end. Objects are never pushed by each other. Works on image-space centres b, like the
learned model.
"""

from __future__ import annotations

import torch


class AnalyticModel:
    def __init__(self, contact_radius_px: float = 8.0) -> None:
        self.radius = contact_radius_px

    def step_b(self, b: torch.Tensor, mask: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """b (B, N, 2) px, mask (B, N), action (B, 2, 2) px [start, end] -> next b."""
        start, end = action[:, None, 0], action[:, None, 1]  # (B, 1, 2)
        d = end - start
        length2 = (d**2).sum(-1).clamp(min=1e-9)
        # first stroke parameter s in [0, 1] with |start + s d - b| <= r (solve the quadratic)
        w = start - b
        a = length2
        half_b = (w * d).sum(-1)
        c = (w**2).sum(-1) - self.radius**2
        disc = half_b**2 - a * c
        s = (-half_b - torch.sqrt(disc.clamp(min=0))) / a
        s = torch.where(c <= 0, torch.zeros_like(s), s)  # starts already in contact
        hit = (disc >= 0) & (s <= 1) & ((s >= 0) | (c <= 0)) & mask
        moved = (1 - s.clamp(0, 1))[..., None] * d
        return b + moved * hit[..., None].to(b.dtype)

    def predict_b(
        self, b: torch.Tensor, mask: torch.Tensor, actions: torch.Tensor
    ) -> list[torch.Tensor]:
        out = []
        for h in range(actions.shape[1]):
            b = self.step_b(b, mask, actions[:, h])
            out.append(b)
        return out
