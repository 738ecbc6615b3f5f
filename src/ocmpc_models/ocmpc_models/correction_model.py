"""The correction model C (paper section 3.4): re-centre a predicted object location on a new
image.

C sees the object's crop in the first image, I^0[b^0] (what the object looks like), and the crop of
the new image at the predicted location, I^t[b]; it regresses the offset db so that b + db lands on
the object's centre. Trained with random jitters around true centres of collected videos; applied
`iterations` times at inference (each pass starts from the previous estimate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .crop_encoder import CropEncoder, crop_at, with_folded_encoder
from .weights_file import WeightsFileModule


@dataclass(frozen=True)
class CorrectionConfig:
    image_size: int = 128
    crop_size: int = 32
    width: int = 16
    max_jitter_px: float = 8.0  # training offsets are drawn uniformly in a disc of this radius
    iterations: int = 2


class CorrectionModel(WeightsFileModule, nn.Module):
    KIND = "ocmpc_correction_model"
    CONFIG = CorrectionConfig

    def __init__(self, config: CorrectionConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or CorrectionConfig()
        self.net = CropEncoder(6, c.width, 2)

    def for_inference(self) -> "CorrectionModel":
        """An eval-mode copy whose network has its BatchNorms folded into its convolutions and
        convolves a few crops without oneDNN (`fold_batch_norm`): the same offsets to float
        rounding, faster, for tracking (the tracker corrects after every frame). A copy that is
        folded already is returned as it is."""
        if not any(isinstance(m, nn.BatchNorm2d) for m in self.net.modules()):
            return self  # folded already
        return with_folded_encoder(self, "net")

    def templates(self, first_images: torch.Tensor, first_b: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [0, 1] and (B, N, 2) px -> (B, N, 3, s, s) appearance crops."""
        return crop_at((first_images - 0.5) / 0.25, first_b, self.config.crop_size)

    def offset(
        self, templates: torch.Tensor, images: torch.Tensor, b: torch.Tensor
    ) -> torch.Tensor:
        """Predicted db (B, N, 2) px for locations b in images (B, 3, H, W)."""
        crops = crop_at((images - 0.5) / 0.25, b, self.config.crop_size)
        return self.net(torch.cat([templates, crops], dim=2)) * self.config.max_jitter_px

    def correct(
        self,
        templates: torch.Tensor,
        images: torch.Tensor,
        b: torch.Tensor,
        mask: torch.Tensor | None = None,
        iterations: int | None = None,
    ) -> torch.Tensor:
        """b re-centred on the objects of `images`; absent objects (mask False) are left as they
        are.
        """
        for _ in range(self.config.iterations if iterations is None else iterations):
            db = self.offset(templates, images, b)
            b = b + (db if mask is None else db * mask[..., None].to(b.dtype))
        return b

    def loss(
        self, first_images, first_b, images, true_b, mask, generator: torch.Generator
    ) -> torch.Tensor:
        """Mean squared error (px^2) of the regressed offset for random jitters around true
        centres.
        """
        r = self.config.max_jitter_px * torch.sqrt(
            torch.rand(true_b.shape[:2], generator=generator)
        )
        angle = 2 * np.pi * torch.rand(true_b.shape[:2], generator=generator)
        jitter = torch.stack([r * torch.cos(angle), r * torch.sin(angle)], -1).to(true_b)
        db = self.offset(self.templates(first_images, first_b), images, true_b + jitter)
        m = mask.to(db.dtype)
        return ((((db + jitter) ** 2).sum(-1)) * m).sum() / m.sum().clamp(min=1)

    def forward(self, *batch):
        return self.loss(*batch)
