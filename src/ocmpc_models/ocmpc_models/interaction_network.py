"""The forward dynamics P: an Interaction Network over object nodes plus one action (gripper) node.

Per object i with location b_i (pixels) and feature f_i, and a push a = (start, end) in pixels:
  robot-object edge   r_i = phi_R(f_i, emb(a), (start - b_i)/s, (end - b_i)/s)
  node state          h_i = phi_H(f_i, r_i)
  object-object edges m_ij = phi_E(h_i, h_j, (b_j - b_i)/s)   (`rounds` rounds of message passing)
                      h_i <- h_i + phi_N(h_i, sum_j m_ij)
  output              (db_i, df_i) = phi_O(h_i);  b_i' = b_i + s db_i,  f_i' = f_i + df_i
with s = `length_scale_px`. `rounds = 0` is the paper's "w/o IN" ablation: each object sees the
action but no other object. Absent objects (mask False) send no messages and are left unchanged.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def _folded(net: nn.Sequential, *parts: torch.Tensor) -> torch.Tensor:
    """`net(torch.cat(parts, -1))` with the parts broadcast against each other, without building
    the broadcast concatenation: the first Linear is applied to each part on its own shape."""
    first = net[0]
    out, i = first.bias, 0
    for part in parts:
        w = first.weight[:, i : i + part.shape[-1]]
        out = out + F.linear(part, w)
        i += part.shape[-1]
    if i != first.in_features:
        raise ValueError(f"parts have {i} features, the layer takes {first.in_features}")
    return net[1:](out)


class InteractionNetwork(nn.Module):
    def __init__(
        self,
        feature_dim: int,
        hidden: int = 128,
        action_dim: int = 32,
        rounds: int = 1,
        length_scale_px: float = 16.0,
        image_size_px: int = 128,
    ) -> None:
        super().__init__()
        self.rounds, self.scale, self.half = rounds, length_scale_px, image_size_px / 2
        self.action_embedding = mlp([6, hidden, action_dim])
        self.robot_edge = mlp([feature_dim + action_dim + 4, hidden, hidden])
        self.node_init = mlp([feature_dim + hidden, hidden, hidden])
        self.object_edge = nn.ModuleList(
            mlp([2 * hidden + 2, hidden, hidden]) for _ in range(rounds)
        )
        self.node_update = nn.ModuleList(mlp([2 * hidden, hidden, hidden]) for _ in range(rounds))
        self.output = mlp([hidden, hidden, 2 + feature_dim])

    def forward(
        self, b: torch.Tensor, f: torch.Tensor, mask: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """b (B, N, 2) px, f (B, N, D), mask (B, N) bool, action (B, 2, 2) px [start, end] -> (b',
        f').
        """
        B, N, _ = b.shape
        s = self.scale
        start, end = action[:, 0], action[:, 1]
        emb = self.action_embedding(
            torch.cat([start / self.half - 1, end / self.half - 1, (end - start) / s], -1)
        )
        rel = torch.cat([(start[:, None] - b) / s, (end[:, None] - b) / s], -1)
        # first layers folded over their concatenated inputs (the same function, fewer FLOPs): the
        # action part once per sample, not per object; the node parts once per node, not per pair
        r = _folded(self.robot_edge, f, emb[:, None], rel)
        h = self.node_init(torch.cat([f, r], -1))
        m = mask.to(h.dtype)
        if self.rounds and N > 1:
            pair = (
                m[:, :, None] * m[:, None, :] * (1 - torch.eye(N, device=b.device, dtype=h.dtype))
            )
            rel_ij = (b[:, None, :, :] - b[:, :, None, :]) / s  # (B, i, j, 2): b_j - b_i
            for edge, update in zip(self.object_edge, self.node_update):
                msg = _folded(edge, h[:, :, None], h[:, None, :], rel_ij) * pair[..., None]
                h = h + update(torch.cat([h, msg.sum(2)], -1))
        out = self.output(h) * m[..., None]
        return b + s * out[..., :2], f + out[..., 2:]
