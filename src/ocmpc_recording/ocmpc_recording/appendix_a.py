"""The paper's real-cell push sampler (appendix A), on any RGB-D frame and any object mask.

Mid-point P_m on an object, start P_s in a square around it and off every object (by a clearance,
so the finger is not lowered onto an edge), end P_e = 2 P_m - P_s: a stroke through P_m. Pixels
become `base` points through depth and the camera matrix. The sim collector passes a background-
subtraction mask (as the paper does); the random_pusher node a depth-height mask, which a real
cell gets without an empty-table photo. No rclpy here.
"""

from __future__ import annotations

import cv2
import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_perception.segmentation import height_above_table


def depth_object_mask(
    depth: np.ndarray,
    camera: CameraModel,
    table_z: float,
    height_min_m: float = 0.01,
    height_max_m: float = 0.1,
    min_area_px: int = 15,
) -> tuple[np.ndarray, int]:
    """(mask, object count) of what stands `height_min_m` above the table in a depth frame.

    Components smaller than `min_area_px` are noise; a component with 3 or more pixels higher
    than `height_max_m` is the robot (segmentation's rule), and neither is an object to push.
    """
    height = height_above_table(depth, camera, table_z)
    above = np.nan_to_num(height, nan=0.0) > height_min_m
    n, labels, stats, _ = cv2.connectedComponentsWithStats(above.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_area_px:
            continue
        keep[k] = (np.nan_to_num(height[labels == k]) > height_max_m).sum() < 3
    return keep[labels], int(keep.sum())


def appendix_a_push(
    mask: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    envelope: PushEnvelope,
    rng: np.random.Generator,
    min_length_m: float = 0.0,
    max_length_m: float | None = None,
    clearance_px: int = 0,
    tries: int = 50,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A push (start, end) in `base` metres through an object of `mask`, within the envelope.

    The square around P_m has half-side max_length / 2 (default: the envelope's longest push), so
    strokes are at most that long; shorter than `min_length_m` (before the envelope's clip) are
    redrawn. Returns None if no object is visible or `tries` draws found no free, valid start.
    """
    if mask.shape != depth.shape or mask.shape != (camera.height, camera.width):
        raise ValueError(
            f"mask {mask.shape}, depth {depth.shape} and camera "
            f"{camera.width}x{camera.height} must agree"
        )
    on = np.argwhere(mask)
    if len(on) == 0:
        return None
    max_length_m = envelope.max_length_m if max_length_m is None else max_length_m
    mpp = camera.metres_per_pixel(0.0)
    square_px = max(2, int(0.5 * max_length_m / mpp))
    blocked = mask
    if clearance_px > 0:
        k = cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * clearance_px + 1, 2 * clearance_px + 1)
        )
        blocked = cv2.dilate(mask.astype(np.uint8), k).astype(bool)
    h, w = mask.shape
    for _ in range(tries):
        vm, um = on[int(rng.integers(len(on)))]
        us = um + int(rng.integers(-square_px, square_px + 1))
        vs = vm + int(rng.integers(-square_px, square_px + 1))
        if not (0 <= us < w and 0 <= vs < h) or blocked[vs, us]:
            continue
        if 2 * np.hypot(us - um, vs - vm) * mpp < min_length_m:
            continue
        ue, ve = np.clip(2 * um - us, 0, w - 1), np.clip(2 * vm - vs, 0, h - 1)
        px = np.array([[us, vs], [ue, ve]], dtype=np.float64)
        pts = camera.pixel_depth_to_base(px, camera.sample_depth(depth, px))
        if not np.isfinite(pts).all():
            continue
        return envelope.clip(pts[0, :2], pts[1, :2])
    return None
