"""The decoder D (CVP-style): object states -> image, used only to regularise the features.

Each object's feature is decoded to an RGBA patch, the patch is splatted at the object's location
(bilinear, differentiable in b), and the objects are composed over a learned background with
alpha-over in index order. Works at `size` px (a downscaled copy of the camera image).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


class ObjectDecoder(nn.Module):
    def __init__(
        self,
        feature_dim: int,
        size: int = 64,
        patch: int = 16,
        width: int = 32,
        image_size_px: int = 128,
    ) -> None:
        super().__init__()
        if patch % 4:
            raise ValueError(f"decoder patch must be a multiple of 4, got {patch}")
        self.size, self.patch, self.scale = size, patch, size / image_size_px
        self.seed_hw = patch // 4
        self.fc = nn.Linear(feature_dim, width * self.seed_hw * self.seed_hw)
        self.up = nn.Sequential(
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(width, width, 4, 2, 1),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(width, width // 2, 4, 2, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(width // 2, 4, 3, 1, 1),
        )
        self.width = width
        self.background = nn.Parameter(torch.full((3, size, size), 0.6))

    def forward(self, b: torch.Tensor, f: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """b (B, N, 2) px of the camera image, f (B, N, D), mask (B, N) -> (B, 3, size, size) in
        [0, 1].
        """
        B, N, _ = f.shape
        x = self.fc(f.reshape(B * N, -1)).reshape(B * N, self.width, self.seed_hw, self.seed_hw)
        rgba = self.up(x)  # (B*N, 4, patch, patch)
        rgb, alpha = torch.sigmoid(rgba[:, :3]), torch.sigmoid(rgba[:, 3:])
        patch = torch.cat([rgb * alpha, alpha], 1)
        # Output pixel (u, v) samples the patch at (u - c) / (patch / 2), c = b in output pixels.
        c = (b.reshape(B * N, 2) + 0.5) * self.scale - 0.5
        coords = torch.arange(self.size, device=f.device, dtype=f.dtype)
        gx = (coords[None, :] - c[:, :1]) / (self.patch / 2)
        gy = (coords[None, :] - c[:, 1:]) / (self.patch / 2)
        grid = torch.stack(torch.broadcast_tensors(gx[:, None, :], gy[:, :, None]), -1)
        layers = F.grid_sample(
            patch, grid, mode="bilinear", padding_mode="zeros", align_corners=False
        )
        layers = (
            layers.reshape(B, N, 4, self.size, self.size)
            * mask.to(f.dtype)[:, :, None, None, None]
        )
        image = self.background.clamp(0, 1)[None].expand(B, -1, -1, -1)
        for n in range(N):  # alpha-over, premultiplied colour
            a = layers[:, n, 3:]
            image = layers[:, n, :3] + (1 - a) * image
        return image
