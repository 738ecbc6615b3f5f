"""The "Imp-Plan" baseline (paper appendix B): the whole frame as one implicit feature, no objects.

g = E(I) from a ResNet-18-topology encoder over the downscaled frame; P(g, a) = g + MLP(g,
emb(a)); a pixel decoder D(g) -> frame regularises the feature space. Same training losses as
the object model, minus locations: |D(g^t) - I^t|_1 + |D(P(g^t, a)) - I^{t+1}|_1 + ||P(g^t, a) -
g^{t+1}||^2. A planner then minimises ||g^H - g^goal||^2. `forward` takes the object model's
batch (b is ignored).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from ocmpc_core.crop_encoder import CropEncoder
from ocmpc_core.weights_file import WeightsFileModule

from .forward_model import unroll
from .interaction_network import mlp


@dataclass(frozen=True)
class ImplicitModelConfig:
    image_size: int = 128
    input_size: int = 64  # the frame is downscaled to this before encoding and decoding
    encoder_width: int = 16
    feature_dim: int = 128
    hidden: int = 256
    decoder_width: int = 32
    weight_recon: float = 1.0
    weight_pred_image: float = 1.0
    weight_feature: float = 1.0


class ImplicitForwardModel(WeightsFileModule, nn.Module):
    KIND = "ocmpc_implicit_model"
    CONFIG = ImplicitModelConfig

    def __init__(self, config: ImplicitModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or ImplicitModelConfig()
        if c.input_size % 16:
            raise ValueError(f"input_size must be a multiple of 16, got {c.input_size}")
        self.encoder = CropEncoder(3, c.encoder_width, c.feature_dim)
        self.action_embedding = mlp([6, c.hidden, 64])
        self.dynamics = mlp([c.feature_dim + 64, c.hidden, c.hidden, c.feature_dim])
        self.seed_hw = c.input_size // 16
        self.fc = nn.Linear(c.feature_dim, c.decoder_width * self.seed_hw**2)
        layers: list[nn.Module] = []
        for _ in range(4):
            layers += [
                nn.ReLU(inplace=True),
                nn.ConvTranspose2d(c.decoder_width, c.decoder_width, 4, 2, 1),
            ]
        self.up = nn.Sequential(
            *layers, nn.ReLU(inplace=True), nn.Conv2d(c.decoder_width, 3, 3, 1, 1)
        )

    def _small(self, images: torch.Tensor) -> torch.Tensor:
        s = self.config.input_size
        return F.interpolate(images, size=(s, s), mode="area")

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [0, 1] -> (B, D)."""
        return self.encoder((self._small(images) - 0.5) / 0.25)

    def step(self, g: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """action (B, 2, 2) px [start, end] of the camera image."""
        half = self.config.image_size / 2
        start, end = action[:, 0], action[:, 1]
        emb = self.action_embedding(
            torch.cat([start / half - 1, end / half - 1, (end - start) / 16], -1)
        )
        return g + self.dynamics(torch.cat([g, emb], -1))

    def predict(self, g: torch.Tensor, actions: torch.Tensor) -> list[torch.Tensor]:
        return unroll(self.step, g, actions)

    def decode(self, g: torch.Tensor) -> torch.Tensor:
        x = self.fc(g).reshape(len(g), self.config.decoder_width, self.seed_hw, self.seed_hw)
        return torch.sigmoid(self.up(x))

    def losses(self, image_t, image_t1, b_t, b_t1, mask, action) -> dict[str, torch.Tensor]:
        c = self.config
        g_t, g_t1 = self.encode(image_t), self.encode(image_t1)
        pred = self.step(g_t, action)
        recon = (self.decode(g_t) - self._small(image_t)).abs().mean()
        pred_img = (self.decode(pred) - self._small(image_t1)).abs().mean()
        feat = ((pred - g_t1) ** 2).sum(-1).mean()
        total = c.weight_recon * recon + c.weight_pred_image * pred_img + c.weight_feature * feat
        zero = torch.zeros((), device=image_t.device)
        return {
            "total": total,
            "recon": recon,
            "pred_image": pred_img,
            "location_px2": zero,
            "feature": feat,
        }

    def forward(self, *batch: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.losses(*batch)
