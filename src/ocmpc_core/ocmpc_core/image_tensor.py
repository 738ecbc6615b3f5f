"""The one conversion from camera pixels to network input: uint8 RGB (..., H, W, 3) -> float (...,
3, H, W).

Every model (encoder, correction, U-Net, implicit baseline) and every trainer sees images through
this, so their scale ([0, 1]) and channel order cannot drift apart.
"""

from __future__ import annotations

import numpy as np
import torch


def rgb_to_tensor(
    rgb: np.ndarray | torch.Tensor, device: torch.device | str | None = None
) -> torch.Tensor:
    """uint8 RGB with channels last -> float in [0, 1], channels before H, W, on `device`,
    contiguous (NCHW memory, not only NCHW shape).

    A single (H, W, 3) image gets a batch axis: (1, 3, H, W). Any leading axes are kept:
    (B, H, W, 3) -> (B, 3, H, W), (B, T, H, W, 3) -> (B, T, 3, H, W).
    """
    x = rgb if isinstance(rgb, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(rgb))
    if x.ndim < 3 or x.shape[-1] != 3:
        raise ValueError(
            f"expected RGB images with channels last (..., H, W, 3), got shape {tuple(x.shape)}"
        )
    if device is not None:
        x = x.to(device)
    if x.ndim == 3:
        x = x[None]
    # contiguous: a moved axis alone leaves channels-last strides, which every conv downstream
    # would inherit (and oneDNN's strided 1x1 backward hangs on those, issue 24). One pass that
    # converts while it transposes, then an in-place divide: the same floats as
    # `.contiguous().float() / 255`, ~5x faster for a training batch (no intermediate copies)
    out = torch.empty((*x.shape[:-3], 3, *x.shape[-3:-1]), dtype=torch.float32, device=x.device)
    out.copy_(x.movedim(-1, -3))
    return out.div_(255.0)
