"""The object-centric forward model of the paper (section 3.1-3.2): encoder E, dynamics P, decoder
D.

State x_n = (b_n, f_n): b = image-space centre (pixels of the camera image the model was trained
at), f = E(crop of the image around b). `predict(state, actions)` unrolls P over H actions,
batched, so a
planner rolls out S x H in one call. Losses follow section 3.2:
  L_recon = |D(x^t) - I^t|_1,   L_pred = |D(P(x^t, a)) - I^{t+1}|_1 + ||P(x^t, a) - x^{t+1}||^2
with the location and feature parts of the last term weighted separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .crop_encoder import CropEncoder, crop_at, with_folded_encoder
from .interaction_network import InteractionNetwork
from .object_decoder import ObjectDecoder
from .weights_file import WeightsFileModule


@dataclass(frozen=True)
class ForwardModelConfig:
    image_size: int = 128  # square camera image the model works in (px)
    crop_size: int = 32  # encoder crop around b (px)
    encoder_width: int = 16  # ResNet-18 stage widths: w, 2w, 4w, 8w
    feature_dim: int = 32
    hidden: int = 128
    action_dim: int = 32
    rounds: int = 1  # object-object message-passing rounds; 0 = "w/o IN"
    length_scale_px: float = 16.0
    decoder_size: int = 64
    decoder_patch: int = 16
    decoder_width: int = 32
    weight_recon: float = 1.0
    weight_pred_image: float = 1.0
    weight_location: float = 1.0  # on squared pixel error
    weight_feature: float = 1.0


def unroll(step, state, actions: torch.Tensor) -> list:
    """Apply `step(state, action)` for each of the H actions (B, H, 2, 2) -> the H successive
    states.
    """
    out = []
    for h in range(actions.shape[1]):
        state = step(state, actions[:, h])
        out.append(state)
    return out


@dataclass
class ObjectStates:
    """A batch of scenes: b (B, N, 2) px, f (B, N, D), mask (B, N) bool (False = no object
    there).
    """

    b: torch.Tensor
    f: torch.Tensor
    mask: torch.Tensor

    def expand(self, samples: int) -> "ObjectStates":
        """Repeat a single scene (B = 1) `samples` times (for CEM rollouts)."""
        return ObjectStates(
            self.b.expand(samples, -1, -1),
            self.f.expand(samples, -1, -1),
            self.mask.expand(samples, -1),
        )


class ForwardModel(WeightsFileModule, nn.Module):
    KIND = "ocmpc_forward_model"
    CONFIG = ForwardModelConfig

    def __init__(self, config: ForwardModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or ForwardModelConfig()
        self.encoder = CropEncoder(3, c.encoder_width, c.feature_dim)
        self.dynamics = InteractionNetwork(
            c.feature_dim, c.hidden, c.action_dim, c.rounds, c.length_scale_px, c.image_size
        )
        self.decoder = ObjectDecoder(
            c.feature_dim, c.decoder_size, c.decoder_patch, c.decoder_width, c.image_size
        )

    def for_planning(self) -> "ForwardModel":
        """An eval-mode copy whose encoder has its BatchNorms folded into its convolutions: the
        same outputs (to ~1e-6) in fewer passes, for the planner, which encodes after every push.
        The model itself keeps its BatchNorms (training, fine-tuning, saving)."""
        return with_folded_encoder(self, "encoder")

    # ---- the three parts ------------------------------------------------------------------------
    def encode(self, images: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> ObjectStates:
        """images (B, 3, H, W) in [0, 1], b (B, N, 2) px (NaN allowed where mask is False)."""
        b = torch.where(mask[..., None], b, torch.zeros_like(b))
        crops = crop_at((images - 0.5) / 0.25, b, self.config.crop_size)
        f = self.encoder(crops) * mask[..., None].to(images.dtype)
        return ObjectStates(b, f, mask)

    def step(self, state: ObjectStates, action: torch.Tensor) -> ObjectStates:
        """One push: action (B, 2, 2) px [start, end]."""
        b, f = self.dynamics(state.b, state.f, state.mask, action)
        return ObjectStates(b, f, state.mask)

    def predict(self, state: ObjectStates, actions: torch.Tensor) -> list[ObjectStates]:
        """Unroll H pushes, actions (B, H, 2, 2) px -> [x^1, ..., x^H]."""
        return unroll(self.step, state, actions)

    def decode(self, state: ObjectStates) -> torch.Tensor:
        return self.decoder(state.b, state.f, state.mask)

    # ---- training -------------------------------------------------------------------------------
    def losses(
        self,
        image_t: torch.Tensor,
        image_t1: torch.Tensor,
        b_t: torch.Tensor,
        b_t1: torch.Tensor,
        mask: torch.Tensor,
        action: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """Section 3.2 losses on a batch of transitions (images (B, 3, H, W) in [0, 1], b in
        px).
        """
        c = self.config
        x_t = self.encode(image_t, b_t, mask)
        x_t1 = self.encode(image_t1, b_t1, mask)
        pred = self.step(x_t, action)
        size = (c.decoder_size, c.decoder_size)
        target_t = F.interpolate(image_t, size=size, mode="area")
        target_t1 = F.interpolate(image_t1, size=size, mode="area")
        m = mask.to(image_t.dtype)
        n = m.sum().clamp(min=1)
        b_true = torch.where(mask[..., None], b_t1, torch.zeros_like(b_t1))
        loc = (((pred.b - b_true) ** 2).sum(-1) * m).sum() / n
        feat = (((pred.f - x_t1.f) ** 2).sum(-1) * m).sum() / n
        recon = (self.decode(x_t) - target_t).abs().mean()
        pred_img = (self.decode(pred) - target_t1).abs().mean()
        total = (
            c.weight_recon * recon
            + c.weight_pred_image * pred_img
            + c.weight_location * loc
            + c.weight_feature * feat
        )
        return {
            "total": total,
            "recon": recon,
            "pred_image": pred_img,
            "location_px2": loc,
            "feature": feat,
        }

    def forward(self, *batch: torch.Tensor) -> dict[str, torch.Tensor]:
        """`losses` (so DistributedDataParallel can wrap the model)."""
        return self.losses(*batch)
