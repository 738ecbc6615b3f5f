"""Fixed-size crops around image locations and the ResNet-18-topology network that embeds them.

Shared by the forward model's object encoder (f = E(I[b])) and the correction model (C(I0[b0],
I[b])). Crops are bilinear samples, so b may be fractional and gradients reach the image. Pixel
convention: integer (u, v) = pixel centre, as in the camera model. No pretrained weights exist
here: trained from scratch, with a configurable width so the weights stay small.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

import torch
from torch import nn
from torch.nn import functional as F


def crop_at(images: torch.Tensor, centres_px: torch.Tensor, size: int) -> torch.Tensor:
    """(B, C, H, W) images, (B, N, 2) pixel centres (u, v) -> (B, N, C, size, size) crops (zeros
    outside).
    """
    B, C, H, W = images.shape
    N = centres_px.shape[1]
    offsets = torch.arange(size, device=images.device, dtype=images.dtype) - (size - 1) / 2
    u = centres_px[..., 0, None] + offsets  # (B, N, size)
    v = centres_px[..., 1, None] + offsets
    gx = (u + 0.5) / W * 2 - 1
    gy = (v + 0.5) / H * 2 - 1
    grid = torch.stack(
        torch.broadcast_tensors(gx[:, :, None, :], gy[:, :, :, None]), dim=-1
    )  # (B,N,s,s,2)
    src = images[:, None].expand(B, N, C, H, W).reshape(B * N, C, H, W)
    out = F.grid_sample(
        src,
        grid.reshape(B * N, size, size, 2),
        mode="bilinear",
        padding_mode="zeros",
        align_corners=False,
    )
    return out.reshape(B, N, C, size, size)


class SubsampledPointwiseConv(nn.Conv2d):
    """A 1x1 convolution with stride s computed as every s-th pixel, then a stride-1 1x1 conv:
    the same function and parameters as `nn.Conv2d(c_in, c_out, 1, s)`, but never oneDNN's
    strided 1x1 kernel, whose backward-weights pass hangs or writes past its workspace for
    channels-last inputs with few input channels (oneDNN issue #6035: AVX2 CPUs hang, AVX-512
    ones crash), whatever memory layout reaches it."""

    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__(c_in, c_out, 1, stride, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s = self.stride
        return F.conv2d(x[..., :: s[0], :: s[1]], self.weight, self.bias)


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.down = None
        if stride != 1 or c_in != c_out:
            self.down = nn.Sequential(
                SubsampledPointwiseConv(c_in, c_out, stride), nn.BatchNorm2d(c_out)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class CropEncoder(nn.Module):
    """ResNet-18 topology (stem + 4 stages x 2 basic blocks, widths w, 2w, 4w, 8w) -> `out_dim`
    vector.

    The stem is a stride-2 5x5 conv without max-pool: crops are small (tens of pixels). The head
    pools the last map (what a crop shows, wherever in the crop), or, given `map_hw` (the last
    map's side: the input side / 16), reads the flattened map, which keeps *where* things are: a
    whole-frame feature needs that (pooled, it barely saw where an object is, docs/imp_plan.md).
    """

    def __init__(self, in_channels: int = 3, width: int = 16, out_dim: int = 32,
                 map_hw: int | None = None) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, width, 5, 2, 2, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
        )
        widths = [width, 2 * width, 4 * width, 8 * width]
        layers, c = [], width
        for i, w in enumerate(widths):
            layers += [BasicBlock(c, w, 1 if i == 0 else 2), BasicBlock(w, w, 1)]
            c = w
        self.stages = nn.Sequential(*layers)
        self.map_hw = map_hw
        self.head = nn.Linear(c * (map_hw or 1) ** 2, out_dim)
        self.memory_format = torch.contiguous_format  # channels_last in `fold_batch_norm`'s copy
        self.native_conv_max_batch = 0  # `fold_batch_norm`'s copy: NATIVE_CONV_MAX_BATCH

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        """(..., C, s, s) crops -> (..., out_dim)."""
        lead = crops.shape[:-3]
        x = crops.reshape(-1, *crops.shape[-3:]).contiguous(memory_format=self.memory_format)
        native = x.device.type == "cpu" and len(x) <= self.native_conv_max_batch
        with without_onednn() if native else nullcontext():  # else: as the user set torch
            x = self.stages(self.stem(x))
        if self.map_hw is None:
            return self.head(x.mean(dim=(2, 3))).reshape(*lead, -1)
        if x.shape[-1] != self.map_hw or x.shape[-2] != self.map_hw:
            raise ValueError(f"input gives a {tuple(x.shape[-2:])} map, the head reads "
                             f"{self.map_hw} x {self.map_hw}")
        return self.head(x.flatten(1)).reshape(*lead, -1)


# at most this many crops, the inference copy convolves with torch's own CPU kernels (im2col +
# GEMM) instead of oneDNN's: on a handful of 32 px crops oneDNN's per-call cost dominates (two
# crops, the planner's usual state: 1.4 against 2.6 ms on the 2-core AMD EPYC; 4: 2.2 vs 2.9),
# from ~8 crops on oneDNN is faster (32: 7 vs 48 ms); the same function to float rounding
NATIVE_CONV_MAX_BATCH = 4


@contextmanager
def without_onednn() -> Iterator[None]:
    """CPU convolutions with torch's own kernels, not oneDNN's (torch's default), and the setting
    as it was afterwards. The switch is process-wide: for inference on the thread that plans, not
    beside a training thread."""
    before = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = before


def _fold_into(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> None:
    """conv <- bn(conv(.)) with bn's running statistics (eval mode)."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    conv.weight = nn.Parameter(conv.weight * scale[:, None, None, None])
    conv.bias = nn.Parameter(bn.bias + (bias - bn.running_mean) * scale)


@torch.no_grad()
def fold_batch_norm(encoder: CropEncoder) -> CropEncoder:
    """An inference copy of `encoder` with every BatchNorm folded into the convolution before
    it, in channels-last memory (oneDNN's own layout: no reorder around each convolution), and
    batches of at most NATIVE_CONV_MAX_BATCH crops convolved without oneDNN: the same function in
    eval mode (to float rounding, ~1e-6), 1.3x (folding) and ~1.8x (native convolutions, two
    crops) faster; what the planner encodes with and the tracker corrects with (the models
    themselves keep their BatchNorms for training)."""
    import copy

    folded = copy.deepcopy(encoder).eval()
    pairs = [(folded.stem, 0, 1)]
    for block in folded.stages:
        pairs += [(block, "conv1", "bn1"), (block, "conv2", "bn2")]
        if block.down is not None:
            pairs.append((block.down, 0, 1))
    for owner, conv, bn in pairs:
        get = (lambda o, k: o[k]) if isinstance(conv, int) else getattr
        _fold_into(get(owner, conv), get(owner, bn))
        if isinstance(bn, int):
            owner[bn] = nn.Identity()
        else:
            setattr(owner, bn, nn.Identity())
    folded.memory_format = torch.channels_last
    folded.native_conv_max_batch = NATIVE_CONV_MAX_BATCH
    return folded.to(memory_format=torch.channels_last).requires_grad_(False)


def with_folded_encoder(model: nn.Module, attribute: str) -> nn.Module:
    """An eval-mode copy of `model` whose CropEncoder `attribute` is `fold_batch_norm`'s copy
    (the encoder is copied once, by the fold); `model` itself is left as it is."""
    import copy

    encoder = getattr(model, attribute)
    inference = copy.deepcopy(model, memo={id(encoder): encoder})  # shares it until replaced
    setattr(inference, attribute, fold_batch_norm(encoder))
    return inference.eval()
