"""`ros2 run ocmpc_sim_bridge make_segmentation_set --out DIR`: annotated images for the U-Net
path.

Renders random scenes of the simulated cell (1-4 objects of the given shapes) and writes
`DIR/images/NNNN.png` with `DIR/masks/NNNN.png` (255 = object), the layout train_segmentation
reads.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from .cell_scene import SHAPES
from .push_cell import CellConfig, PushCell


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--images", type=int, default=30, help="how many (the paper annotated ~30)")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--shapes", default=",".join(SHAPES))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = Path(a.out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "masks").mkdir(parents=True, exist_ok=True)
    cell = PushCell(CellConfig(image_width=a.size, image_height=a.size))
    shapes = tuple(s for s in a.shapes.split(",") if s)
    for i in range(a.images):
        cell.reset(a.seed * 100_003 + i, n_objects=1 + i % 4, shapes=shapes)
        frame = cell.render()
        cv2.imwrite(str(out / "images" / f"{i:04d}.png"), frame.rgb[:, :, ::-1])
        cv2.imwrite(
            str(out / "masks" / f"{i:04d}.png"),
            np.where(frame.segmentation > 0, 255, 0).astype(np.uint8),
        )
    cell.close()
    print(f"make_segmentation_set: wrote {a.images} image/mask pairs to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
