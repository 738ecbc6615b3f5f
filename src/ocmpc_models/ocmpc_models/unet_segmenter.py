"""The learned segmentation path (paper section 4.1): a small U-Net, trainable from ~30 annotated
images.

Predicts per-pixel "object" logits from an RGB image; `mask(rgb)` thresholds them. Any image size
divisible by 2**depth works, so the same weights serve 128 px and 480 px frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ocmpc_core.image_tensor import rgb_to_tensor

from .weights_file import WeightsFileModule


@dataclass(frozen=True)
class UNetConfig:
    width: int = 8
    depth: int = 3


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNetSegmenter(WeightsFileModule, nn.Module):
    KIND = "ocmpc_unet_segmenter"
    CONFIG = UNetConfig

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or UNetConfig()
        widths = [c.width * 2**i for i in range(c.depth + 1)]
        self.down = nn.ModuleList(
            [_block(3, widths[0])] + [_block(widths[i], widths[i + 1]) for i in range(c.depth)]
        )
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(widths[i + 1], widths[i], 2, 2) for i in reversed(range(c.depth))
        )
        self.merge = nn.ModuleList(
            _block(2 * widths[i], widths[i]) for i in reversed(range(c.depth))
        )
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [0, 1] -> (B, 1, H, W) logits."""
        x = (images - 0.5) / 0.25
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        for up, merge, skip in zip(self.up, self.merge, reversed(skips[:-1])):
            x = merge(torch.cat([up(x), skip], 1))
        return self.head(x)

    @torch.no_grad()
    def mask(self, rgb: np.ndarray, threshold: float = 0.5) -> np.ndarray:
        h, w = rgb.shape[:2]
        k = 2**self.config.depth
        if h % k or w % k:
            raise ValueError(f"U-Net needs image sides divisible by {k}, got {w}x{h}")
        was_training = self.training
        self.eval()
        logits = self(rgb_to_tensor(rgb))
        self.train(was_training)
        return (torch.sigmoid(logits)[0, 0] > threshold).numpy()
