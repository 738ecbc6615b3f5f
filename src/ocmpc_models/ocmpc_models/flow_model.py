"""The "Flow" and "Flow-GT" baselines (paper appendix B, after Ebert et al. 2017's SNA/CDNA):
predict transformation kernels that reconstruct the next frame, and move designated pixels with
them. Given the (downscaled) frame and the push, drawn into two extra input channels (Gaussians at
its start and end) and tiled as a vector at the bottleneck, a small conv encoder-decoder predicts K
normalised k x k kernels and K + 1 per-pixel compositing masks (mask 0 keeps the pixel where it is;
the masks are predicted at half the input size and upsampled, to keep a CEM rollout of 200 samples
within reach of a CPU). Any map M is moved by them: M' = m_0 M + sum_i m_i (kernel_i * M), the next
frame being the frame so moved. A designated pixel is a probability map moved the same way; its
location is the map's mean. Training: the moved frame against the next one (L1, changed pixels
weighed `change_weight` times more, as the implicit baseline: an object is ~1 % of the frame).
Flow-GT (`weight_location` > 0) also moves a map at each true centre and minimises the distance of
the moved map's expected location to the next true centre (appendix B). Trained on the map's
expected distance E_p ||x - b|| instead, it did not learn to move the map in 1200 steps (2.76 px
against no motion's 2.8; the map's own spread is a floor of that loss) while Flow, on frames only,
was at 1.45 px. `location_px2` (the squared distance of the moved map's mean to the next centre)
and `expected_distance_px` are reported for both.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .weights_file import WeightsFileModule


@dataclass(frozen=True)
class FlowModelConfig:
    image_size: int = 128
    input_size: int = 64  # frames (and designated-pixel maps) live at this size
    kernels: int = 4
    kernel_size: int = 9  # +-4 px at 64: +-3.8 cm of motion in one push
    width: int = 16
    push_sigma_px: float = 1.5  # the push's start/end drawn as Gaussians of this size (input px)
    location_sigma_px: float = 1.0  # a designated pixel's initial spread (input px)
    change_weight: float = 20.0
    change_threshold: float = 0.08
    # > 0: Flow-GT, weight per pixel of location error (0.01: 1.5 px, a typical push's error
    # before training, weighs as much as the frame's L1 then)
    weight_location: float = 0.0


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Module:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride, 1), nn.GroupNorm(4, c_out),
                         nn.ReLU(inplace=True))


class FlowModel(WeightsFileModule, nn.Module):
    KIND = "ocmpc_flow_model"
    CONFIG = FlowModelConfig

    def __init__(self, config: FlowModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or FlowModelConfig()
        if c.input_size % 8 or c.kernel_size % 2 == 0:
            raise ValueError(f"input_size must be a multiple of 8 and kernel_size odd, got {c}")
        w = c.width
        self.down1 = _conv(5, w, 2)  # s/2
        self.down2 = _conv(w, 2 * w, 2)  # s/4
        self.down3 = _conv(2 * w, 4 * w, 2)  # s/8
        self.bottleneck = _conv(4 * w + 6, 4 * w)
        self.kernel_head = nn.Linear(4 * w, c.kernels * c.kernel_size**2)
        self.up3 = _conv(4 * w + 2 * w, w)
        self.up2 = _conv(w + w, w)
        self.mask_head = nn.Conv2d(w, c.kernels + 1, 3, 1, 1)  # at s/2, then upsampled

    # ---- geometry: 128-px image coordinates <-> the model's input grid ---------------------
    @property
    def scale(self) -> float:
        return self.config.input_size / self.config.image_size

    def _grid(self, device) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.config.input_size
        xs = (torch.arange(s, device=device, dtype=torch.float32) + 0.5) / self.scale - 0.5
        return xs[None, :].expand(s, s), xs[:, None].expand(s, s)  # (s, s) u, v in image px

    def gaussian_maps(self, points_px: torch.Tensor, sigma_input_px: float) -> torch.Tensor:
        """(B, N, 2) image px -> (B, N, s, s) normalised Gaussian maps on the input grid."""
        u, v = self._grid(points_px.device)
        sigma = sigma_input_px / self.scale
        d2 = (u - points_px[..., 0, None, None]) ** 2 + (v - points_px[..., 1, None, None]) ** 2
        maps = torch.exp(-d2 / (2 * sigma**2))
        return maps / maps.sum((-2, -1), keepdim=True).clamp_min(1e-12)

    def expected_px(self, maps: torch.Tensor) -> torch.Tensor:
        """(B, N, s, s) probability maps -> (B, N, 2) mean location in image px."""
        u, v = self._grid(maps.device)
        p = maps / maps.sum((-2, -1), keepdim=True).clamp_min(1e-12)
        return torch.stack([(p * u).sum((-2, -1)), (p * v).sum((-2, -1))], -1)

    def small(self, images: torch.Tensor) -> torch.Tensor:
        s = self.config.input_size
        return images if images.shape[-1] == s else F.interpolate(images, (s, s), mode="area")

    # ---- the model -------------------------------------------------------------------------
    def transformation(self, small: torch.Tensor, action: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """small (B, 3, s, s) in [0, 1], action (B, 2, 2) image px [start, end] -> kernels
        (B, K, k, k) (each sums to 1), masks (B, K + 1, s, s) (summing to 1 per pixel)."""
        c = self.config
        push_maps = self.gaussian_maps(action, c.push_sigma_px)
        push_maps = push_maps / push_maps.amax((-2, -1), keepdim=True).clamp_min(1e-12)
        x0 = torch.cat([(small - 0.5) / 0.25, push_maps], 1)
        x1 = self.down1(x0)
        x2 = self.down2(x1)
        x3 = self.down3(x2)
        half = c.image_size / 2
        a = torch.cat([action[:, 0] / half - 1, action[:, 1] / half - 1,
                       (action[:, 1] - action[:, 0]) / 16], -1)
        h = self.bottleneck(torch.cat([x3, a[:, :, None, None].expand(-1, -1, *x3.shape[-2:])], 1))
        kernels = self.kernel_head(h.mean((-2, -1))).reshape(len(small), c.kernels, -1)
        kernels = kernels.softmax(-1).reshape(len(small), c.kernels, c.kernel_size, c.kernel_size)
        up = lambda y, skip: torch.cat(  # noqa: E731
            [F.interpolate(y, size=skip.shape[-2:], mode="nearest"), skip], 1)
        y = self.up2(up(self.up3(up(h, x2)), x1))
        logits = F.interpolate(self.mask_head(y), size=small.shape[-2:], mode="bilinear",
                               align_corners=False)
        return kernels, logits.softmax(1)

    @staticmethod
    def move(maps: torch.Tensor, kernels: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        """Apply a transformation to maps (B, C, s, s): m_0 M + sum_i m_i (kernel_i * M)."""
        b, ch, s, _ = maps.shape
        k = kernels.shape[1]
        weight = kernels[:, None].expand(b, ch, k, *kernels.shape[-2:]).reshape(
            b * ch * k, 1, *kernels.shape[-2:])
        x = maps.reshape(1, b * ch, s, s).repeat_interleave(k, 1)
        moved = F.conv2d(x, weight, padding=kernels.shape[-1] // 2, groups=b * ch * k)
        moved = moved.reshape(b, ch, k, s, s)
        return masks[:, None, 0] * maps + (masks[:, None, 1:] * moved).sum(2)

    def step(self, small: torch.Tensor, maps: torch.Tensor, action: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor]:
        """One push: (next small frame, moved maps)."""
        kernels, masks = self.transformation(small, action)
        moved = self.move(torch.cat([small, maps], 1), kernels, masks)
        return moved[:, :3].clamp(0, 1), moved[:, 3:]

    def track(self, images: torch.Tensor, b: torch.Tensor, actions: torch.Tensor,
              maps: torch.Tensor | None = None) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Designated pixels at b (B, N, 2) (or given `maps`) through H pushes (B, H, 2, 2),
        each frame predicted from the last: ([(B, N, 2)] x H locations, the final maps)."""
        small = self.small(images)
        if maps is None:
            maps = self.gaussian_maps(b, self.config.location_sigma_px)
        out = []
        for h in range(actions.shape[1]):
            small, maps = self.step(small, maps, actions[:, h])
            out.append(self.expected_px(maps))
        return out, maps

    def losses(self, image_t, image_t1, b_t, b_t1, mask, action) -> dict[str, torch.Tensor]:
        c = self.config
        small_t, small_t1 = self.small(image_t), self.small(image_t1)
        kernels, masks = self.transformation(small_t, action)
        maps = self.gaussian_maps(b_t, c.location_sigma_px)
        moved = self.move(torch.cat([small_t, maps], 1), kernels, masks)
        changed = ((small_t1 - small_t).abs().amax(1, keepdim=True) > c.change_threshold).float()
        w = 1.0 + c.change_weight * F.max_pool2d(changed, 3, 1, 1)
        pred_img = (w * (moved[:, :3] - small_t1).abs()).sum() / (w.sum() * 3)
        p = moved[:, 3:] / moved[:, 3:].sum((-2, -1), keepdim=True).clamp_min(1e-12)
        u, v = self._grid(p.device)
        dist = torch.sqrt((u - b_t1[..., 0, None, None]) ** 2
                          + (v - b_t1[..., 1, None, None]) ** 2 + 1e-6)
        m = mask.float()
        n = m.sum().clamp_min(1.0)
        expected_distance = ((p * dist).sum((-2, -1)) * m).sum() / n
        error = ((self.expected_px(p) - b_t1) ** 2).sum(-1)
        location_px2 = (error * m).sum() / n
        location_px = (torch.sqrt(error + 1e-6) * m).sum() / n
        total = pred_img + c.weight_location * location_px
        zero = torch.zeros((), device=image_t.device)
        return {"total": total, "recon": zero, "pred_image": pred_img,
                "location_px2": location_px2.detach(), "feature": zero,
                "expected_distance_px": expected_distance.detach(),
                "location_px": location_px.detach()}

    def forward(self, *batch: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.losses(*batch)
