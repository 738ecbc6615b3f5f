"""`ros2 run ocmpc_training train_segmentation --images DIR --masks DIR --out models/segmenter`.

Pairs are PNG files of the same name in the two folders (mask: non-zero = object). Every 5th pair
is held out; the rest is augmented with flips and 90-degree turns. Reports held-out IoU, writes the
weights (.safetensors + .json) and a model card (.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_models.unet_segmenter import UNetConfig, UNetSegmenter

from .trainer import Trainer


def load_pairs(images: Path, masks: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    names = sorted(p.name for p in Path(images).glob("*.png"))
    if not names:
        raise ValueError(f"{images}: no PNG images")
    rgbs, ms = [], []
    for name in names:
        img = cv2.imread(str(Path(images) / name), cv2.IMREAD_COLOR)
        mask = cv2.imread(str(Path(masks) / name), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"{Path(images) / name}: cannot be read")
        if mask is None:
            raise ValueError(f"{Path(masks) / name}: missing or unreadable mask for {name}")
        if mask.shape != img.shape[:2]:
            raise ValueError(f"{name}: mask {mask.shape} and image {img.shape[:2]} differ in size")
        rgbs.append(img[:, :, ::-1])
        ms.append(mask > 0)
    return np.stack(rgbs), np.stack(ms), names


def iou(model: UNetSegmenter, rgbs: np.ndarray, masks: np.ndarray) -> float:
    inter = union = 0
    for rgb, m in zip(rgbs, masks):
        p = model.mask(rgb)
        inter += (p & m).sum()
        union += (p | m).sum()
    return float(inter / max(union, 1))


def train(
    rgbs: np.ndarray,
    masks: np.ndarray,
    config: UNetConfig,
    steps: int,
    batch: int,
    lr: float,
    seed: int,
    progress: bool = True,
    work: Path | None = None,
) -> UNetSegmenter:
    """Train the U-Net on (image, mask) pairs (the one `Trainer` loop; no validation split: the
    IoU on the held-out pairs is measured after). `work`: checkpoints and the loss plot."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = UNetSegmenter(config)
    x_all = rgb_to_tensor(rgbs)
    y_all = torch.from_numpy(masks).float()[:, None]

    def step_losses(net, rng):
        """A batch under a random quarter turn and mirror; BCE + soft Dice."""
        idx = rng.integers(0, len(x_all), batch)
        x, y = x_all[idx], y_all[idx]
        k = int(rng.integers(4))
        x, y = torch.rot90(x, k, (2, 3)), torch.rot90(y, k, (2, 3))
        if rng.random() < 0.5:
            x, y = x.flip(3), y.flip(3)
        logits = net(x)
        prob = torch.sigmoid(logits)
        dice = 1 - (2 * (prob * y).sum() + 1) / (prob.sum() + y.sum() + 1)
        return {"total": F.binary_cross_entropy_with_logits(logits, y) + dice}

    Trainer("train_segmentation", steps, lr, work=work, progress=progress,
            panels=[("total", "BCE + Dice", True)] if work is not None else None).fit(
        model, step_losses, rng)
    return model


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", required=True)
    ap.add_argument("--masks", required=True)
    ap.add_argument("--out", required=True, help="weights stem, e.g. models/segmenter")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--width", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    try:
        rgbs, masks, names = load_pairs(Path(a.images), Path(a.masks))
    except ValueError as exc:
        print(f"train_segmentation: {exc}", file=sys.stderr)
        return 2
    held = np.arange(len(names)) % 5 == 4
    if held.all() or not held.any():
        held = np.zeros(len(names), bool)
        held[-1] = True
    t0 = time.perf_counter()
    model = train(
        rgbs[~held], masks[~held], UNetConfig(width=a.width), a.steps, a.batch, a.lr, a.seed
    )
    wall = time.perf_counter() - t0
    score = iou(model, rgbs[held], masks[held])
    out = Path(a.out)
    model.save(
        out,
        training={
            "images": a.images,
            "pairs": len(names),
            "held_out": int(held.sum()),
            "steps": a.steps,
            "held_out_iou": round(score, 4),
            "wall_time_s": round(wall, 1),
        },
    )
    out.with_suffix(".md").write_text(
        f"# Model card: `{out.name}`\n\nU-Net segmenter (width {a.width}) trained by "
        f"`ros2 run ocmpc_training train_segmentation {' '.join(sys.argv[1:])}` on "
        f"{int((~held).sum())} "
        f"annotated images ({int(held.sum())} held out) in {wall:.0f} s; held-out IoU "
        f"{score:.3f}.\n"
    )
    print(
        f"train_segmentation: {len(names)} pairs, held-out IoU {score:.3f}, {wall:.0f} s; wrote "
        f"{out}.safetensors"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
