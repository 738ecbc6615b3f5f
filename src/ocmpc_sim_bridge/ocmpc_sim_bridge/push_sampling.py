"""Random pushes for data collection: the paper's synthetic protocol and the real cell's (appendix
A).

Both return a push (start, end) in `base` metres that passes the envelope check.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_perception.background_subtraction import foreground_mask

EDGE_M = 0.06  # an object closer than this to the workspace edge is pushed back inwards
TOWARD_OTHER_P = 0.5  # with several objects, this share of pushes heads at another object


def random_push(
    centres_xy: np.ndarray,
    envelope: PushEnvelope,
    rng: np.random.Generator,
    occupied: Callable[[np.ndarray], bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic protocol: pick an object, start 2-8 cm from its centre, stroke roughly through it.

    Objects near the workspace edge are pushed inwards, so random videos keep objects in view. With
    several objects, a share `TOWARD_OTHER_P` of pushes heads (noisily) at another object: with
    uniform headings only ~2 % of moving pushes made two objects move, too few to learn
    interaction. With `occupied` (xy -> bool), starts on an object are redrawn (up to 40 times).
    """
    centres_xy = np.asarray(centres_xy)
    k = int(rng.integers(len(centres_xy)))
    target = centres_xy[k]
    lo = np.array([envelope.x_min, envelope.y_min]) + EDGE_M
    hi = np.array([envelope.x_max, envelope.y_max]) - EDGE_M
    inward = np.clip(target, lo, hi) - target
    others = np.delete(centres_xy, k, axis=0)
    if np.linalg.norm(inward) > 1e-6:
        base = np.arctan2(inward[1], inward[0])
        heading = base + rng.uniform(-np.pi / 3, np.pi / 3)
    elif len(others) and rng.random() < TOWARD_OTHER_P:
        to_other = others[int(rng.integers(len(others)))] - target
        heading = np.arctan2(to_other[1], to_other[0]) + rng.normal(0.0, 0.35)
    else:
        heading = rng.uniform(-np.pi, np.pi)
    for attempt in range(40):
        if attempt >= 20:  # the chosen side is crowded: try any side
            heading = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(heading), np.sin(heading)])
        start = target - rng.uniform(0.02, 0.08) * direction
        if occupied is None or not occupied(start):
            break
    wobble = heading + rng.normal(0.0, 0.2)
    end = start + rng.uniform(0.3, 1.0) * envelope.max_length_m * np.array(
        [np.cos(wobble), np.sin(wobble)]
    )
    return envelope.clip(start, end)


def appendix_a_push(
    rgb: np.ndarray,
    depth: np.ndarray,
    background: np.ndarray,
    camera: CameraModel,
    envelope: PushEnvelope,
    rng: np.random.Generator,
    square_px: int | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The real cell's procedure, on any RGB-D frame.

    Mask by background subtraction; sample a pixel on an object as the push mid-point P_m;
    sample the start P_s in a square around P_m, off the objects; the end is P_e = 2 P_m - P_s
    (a stroke through P_m); pixels -> 3D via depth and the camera matrix. Returns None if no
    object is visible.
    """
    mask = foreground_mask(rgb, background)
    on = np.argwhere(mask)
    if len(on) == 0:
        return None
    if square_px is None:  # half a max-length stroke from the mid-point, in pixels
        square_px = max(2, int(0.5 * envelope.max_length_m / camera.metres_per_pixel(0.0)))
    h, w = mask.shape
    for _ in range(50):
        vm, um = on[int(rng.integers(len(on)))]
        us, vs = (
            um + rng.integers(-square_px, square_px + 1),
            vm + rng.integers(-square_px, square_px + 1),
        )
        if not (0 <= us < w and 0 <= vs < h) or mask[vs, us] or (us, vs) == (um, vm):
            continue
        ue, ve = np.clip(2 * um - us, 0, w - 1), np.clip(2 * vm - vs, 0, h - 1)
        px = np.array([[us, vs], [ue, ve]], dtype=np.float64)
        pts = camera.pixel_depth_to_base(px, camera.sample_depth(depth, px))
        if not np.isfinite(pts).all():
            continue
        return envelope.clip(pts[0, :2], pts[1, :2])
    return None
