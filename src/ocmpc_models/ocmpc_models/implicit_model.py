"""The "Imp-Plan" baseline (paper appendix B): the whole frame as one implicit feature, no objects.

g = E(I) from a ResNet-18-topology encoder over the downscaled frame; P(g, a) = g + MLP(g,
emb(a)); a pixel decoder D(g) -> frame regularises the feature space. Same training losses as
the object model, minus locations: |D(g^t) - I^t|_1 + |D(P(g^t, a)) - I^{t+1}|_1 + ||P(g^t, a) -
g^{t+1}||^2. A planner then minimises ||g^H - g^goal||^2. `forward` takes the object model's
batch (b is ignored).

Two weightings keep the objects in the feature (docs/imp_plan.md: trained without them, the
feature barely saw where an object is and the dynamics predicted the same drift for every push):
the pixel terms weigh the pixels that change between I^t and I^{t+1} `change_weight` times more
(an object is ~1 % of the frame), and the feature term is measured against the size of the true
change, ||P(g^t, a) - g^{t+1}||^2 / E||g^{t+1} - g^t||^2 (1.0: no better than predicting no
change), so it cannot be met by predicting no change; it trains the dynamics only (the encoder
is shaped by the pixel terms, through D(P(g^t, a)) too). `change_weight` 0 and
`relative_feature_loss` false give the plain losses.

With `weight_inverse` > 0 the model also has an inverse head I(g^t, g^{t+1}) -> the push, trained
jointly (|I - a|^2 on the push's normalised pixel coordinates): the Imp-Inv baseline (Agrawal et
al. 2016, as the paper's appendix B), applied greedily as I(g^now, g^goal). Imp-Plan is, in the
paper's words, "a variant of Imp-Inv" with the pixel decoder added: the inverse head shapes its
feature too (trained without it, the feature's distance to the goal did not fall as the object
approached it, docs/imp_plan.md).

`null_push_fraction`: the collected pushes are all aimed at objects (appendix A), but Imp-Plan's
CEM searches the whole table (it has no locations): trained on the data alone, its dynamics
predicted a push 8 cm from any object to change the feature by 74 % of a typical push's true
change, and CEM chose such pushes. This share of each batch is replaced by (I^t, a push that
passes at least `null_clearance` of the image side from every object centre, I^t), what such a
push does (the finger is out of the frame when it is taken); no inverse term on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .crop_encoder import CropEncoder
from .forward_model import unroll
from .interaction_network import mlp
from .weights_file import WeightsFileModule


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
    change_weight: float = 20.0  # pixel terms: weight of a changed pixel (1 + this) vs a still one
    change_threshold: float = 0.08  # a pixel changed if a channel moved this much (0..1)
    relative_feature_loss: bool = True
    # the encoder's head reads its flattened last map (keeps where things are) instead of pooling
    spatial_feature: bool = True
    weight_inverse: float = 0.0  # > 0: an inverse head (Imp-Inv; Imp-Plan is its variant)
    # share of each batch's transitions replaced by a push that touches nothing (frame unchanged)
    null_push_fraction: float = 0.0
    # such a push passes this far (share of the image side) off every object centre: 0.2 x 128 px
    # is 8.8 cm on the sim cell, clear of the largest L (bounding radius < 7 cm) and the finger
    null_clearance: float = 0.2


class ImplicitForwardModel(WeightsFileModule, nn.Module):
    KIND = "ocmpc_implicit_model"
    CONFIG = ImplicitModelConfig

    def __init__(self, config: ImplicitModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or ImplicitModelConfig()
        if c.input_size % 16:
            raise ValueError(f"input_size must be a multiple of 16, got {c.input_size}")
        self.encoder = CropEncoder(3, c.encoder_width, c.feature_dim,
                                   c.input_size // 16 if c.spatial_feature else None)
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
        if c.weight_inverse > 0:
            self.inverse = mlp([2 * c.feature_dim, c.hidden, c.hidden, 4])

    def _small(self, images: torch.Tensor) -> torch.Tensor:
        s = self.config.input_size
        return F.interpolate(images, size=(s, s), mode="area")

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [0, 1] -> (B, D)."""
        return self.encoder((self._small(images) - 0.5) / 0.25)

    def _normalised(self, action: torch.Tensor) -> torch.Tensor:
        """(B, 2, 2) px -> (B, 4) in about [-1, 1]."""
        return (action / (self.config.image_size / 2) - 1).reshape(len(action), 4)

    def infer_push(self, g: torch.Tensor, g_goal: torch.Tensor) -> torch.Tensor:
        """The inverse head: the push (B, 2, 2) px [start, end] that takes g towards g_goal."""
        if not hasattr(self, "inverse"):
            raise RuntimeError("this implicit model has no inverse head (weight_inverse 0)")
        half = self.config.image_size / 2
        return ((self.inverse(torch.cat([g, g_goal], -1)) + 1) * half).reshape(len(g), 2, 2)

    def step(self, g: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """action (B, 2, 2) px [start, end] of the camera image."""
        half = self.config.image_size / 2
        start, end = action[:, 0], action[:, 1]
        emb = self.action_embedding(
            torch.cat([start / half - 1, end / half - 1, (end - start) / 16], -1)
        )
        return g + self.dynamics(torch.cat([g, emb], -1))

    def relative_feature_error(self, g0: torch.Tensor, action: torch.Tensor, g1: torch.Tensor,
                               scale: float | None = None) -> torch.Tensor:
        """E||step(g0, a) - g1||^2 relative to the true change E||g1 - g0||^2 (of this batch, or
        `scale`: the dynamics stage's dataset mean, steadier than a batch's)."""
        if scale is None:
            scale = ((g1 - g0) ** 2).sum(-1).mean() + 1e-8
        return ((self.step(g0, action) - g1) ** 2).sum(-1).mean() / scale

    def predict(self, g: torch.Tensor, actions: torch.Tensor) -> list[torch.Tensor]:
        return unroll(self.step, g, actions)

    def decode(self, g: torch.Tensor) -> torch.Tensor:
        x = self.fc(g).reshape(len(g), self.config.decoder_width, self.seed_hw, self.seed_hw)
        return torch.sigmoid(self.up(x))

    def _pixel_weights(self, small_t: torch.Tensor, small_t1: torch.Tensor) -> torch.Tensor:
        """(B, 1, s, s): 1 + change_weight where the frame changes (grown by a pixel)."""
        c = self.config
        changed = ((small_t1 - small_t).abs().amax(1, keepdim=True) > c.change_threshold).float()
        return 1.0 + c.change_weight * F.max_pool2d(changed, 3, 1, 1)

    def null_pushes(self, b_t: torch.Tensor, mask: torch.Tensor, action: torch.Tensor,
                    tries: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 2, 2) random pushes within the batch's push extent, as long as its pushes, whose
        stroke passes `null_clearance` off every object centre; and (B,) bool where one was found
        (the others keep their push)."""
        c = self.config
        clearance = c.null_clearance * c.image_size
        pts = action.reshape(-1, 2)
        lo, hi = pts.min(0).values, pts.max(0).values
        lengths = (action[:, 1] - action[:, 0]).norm(dim=-1)
        b = len(action)
        start = lo + (hi - lo) * torch.rand(b, tries, 2, device=action.device)
        angle = 2 * torch.pi * torch.rand(b, tries, device=action.device)
        length = lengths[torch.randint(0, b, (b, tries), device=action.device)]
        end = start + length[..., None] * torch.stack([angle.cos(), angle.sin()], -1)
        ab = (end - start)[:, :, None]  # (B, tries, 1, 2) against (B, 1, N, 2) centres
        ap = b_t[:, None] - start[:, :, None]
        t = ((ap * ab).sum(-1) / (ab**2).sum(-1).clamp_min(1e-9)).clamp(0, 1)
        gap = (ap - t[..., None] * ab).norm(dim=-1)  # (B, tries, N)
        gap = torch.where(mask[:, None], gap, torch.full_like(gap, float("inf"))).amin(-1)
        best = gap.argmax(1)
        found = gap.gather(1, best[:, None])[:, 0] > clearance
        rows = torch.arange(b, device=action.device)
        pushes = torch.stack([start[rows, best], end[rows, best]], 1)
        return torch.where(found[:, None, None], pushes, action), found

    def mix_in_null_pushes(self, b_t: torch.Tensor, mask: torch.Tensor, action: torch.Tensor
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """A `null_push_fraction` share of the pushes replaced by `null_pushes` (where one was
        found): (the pushes, (B,) bool which were replaced: their next state is the current)."""
        pushes, found = self.null_pushes(b_t, mask, action)
        chosen = torch.rand(len(action), device=action.device) < self.config.null_push_fraction
        null = chosen & found
        return torch.where(null[:, None, None], pushes, action), null

    def losses(self, image_t, image_t1, b_t, b_t1, mask, action) -> dict[str, torch.Tensor]:
        c = self.config
        null = torch.zeros(len(action), dtype=torch.bool, device=action.device)
        if c.null_push_fraction > 0 and self.training:
            action, null = self.mix_in_null_pushes(b_t, mask, action)
            image_t1 = torch.where(null[:, None, None, None], image_t, image_t1)
        small_t, small_t1 = self._small(image_t), self._small(image_t1)
        g_t, g_t1 = self.encode(image_t), self.encode(image_t1)
        pred = self.step(g_t, action)
        w = self._pixel_weights(small_t, small_t1)
        weighted_l1 = lambda x, y: (w * (x - y).abs()).sum() / (w.sum() * 3)  # noqa: E731
        recon = weighted_l1(self.decode(g_t), small_t)
        pred_img = weighted_l1(self.decode(pred), small_t1)
        if c.relative_feature_loss:  # trains the dynamics only: through the encoder, a ratio
            # to the true change would reward features that do not change (it diverged so)
            feat = self.relative_feature_error(g_t.detach(), action, g_t1.detach())
        else:
            feat = ((pred - g_t1) ** 2).sum(-1).mean()
        total = c.weight_recon * recon + c.weight_pred_image * pred_img + c.weight_feature * feat
        zero = torch.zeros((), device=image_t.device)
        out = {"recon": recon, "pred_image": pred_img, "location_px2": zero, "feature": feat}
        if c.weight_inverse > 0:  # not on null pushes: any push that touches nothing fits those
            inferred = self.inverse(torch.cat([g_t, g_t1], -1))
            keep = (~null).float()
            error = ((inferred - self._normalised(action)) ** 2).sum(-1)
            out["inverse"] = (error * keep).sum() / keep.sum().clamp_min(1.0)
            total = total + c.weight_inverse * out["inverse"]
        return {"total": total, **out}

    def forward(self, *batch: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.losses(*batch)
