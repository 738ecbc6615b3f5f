"""Objects the robot must not touch (a fragile object on a real table): the one keep-out check.

The finger comes down vertically above a push's start, strokes along the table to its end and
goes up vertically there (ocmpc_sawyer.push_path; the simulated finger does the same), and moves
between pushes above the objects. So its whole path below the safe height is the stroke's
segment, and a push keeps clear of an object when every point of that segment is at least
`radius_m` from the object's centre (on the table plane). `radius_m` covers the object's own
bounding radius, the finger's and a margin. The planners sample and check with it, the
executors refuse with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .push_envelope import PushRejected


def stroke_clearance(starts: np.ndarray, ends: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Distance from each stroke [start, end] to each centre, on the table (metres).

    starts, ends: (..., 2); centres: (..., K, 2) with the same leading shape (or broadcastable)
    -> (..., K).
    """
    a = np.asarray(starts, dtype=np.float64)[..., None, :]
    d = np.asarray(ends, dtype=np.float64)[..., None, :] - a
    p = np.asarray(centres, dtype=np.float64) - a
    length2 = (d * d).sum(-1)
    s = np.clip((p * d).sum(-1) / np.maximum(length2, 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - s[..., None] * d, axis=-1)


@dataclass(frozen=True)
class KeepOut:
    """Centres (K, 2) of the objects not to touch (metres, `base`) and the clearance radius."""

    centres_m: np.ndarray
    radius_m: float
    labels: tuple[str, ...] = ()  # how to name each in a refusal (default "object k")

    def __post_init__(self) -> None:
        c = np.asarray(self.centres_m, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(c).all():
            raise ValueError(f"keep-out centres must be finite, got {c.tolist()}")
        if not self.radius_m > 0:
            raise ValueError(f"keep-out radius must be positive, got {self.radius_m}")
        object.__setattr__(self, "centres_m", c)

    def clear(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(...,) bool: which strokes keep `radius_m` from every centre."""
        if len(self.centres_m) == 0:
            return np.ones(np.shape(starts)[:-1], dtype=bool)
        return (stroke_clearance(starts, ends, self.centres_m) >= self.radius_m).all(-1)

    def check(self, start_xy, end_xy) -> None:
        """Raise PushRejected naming the object a push would pass too close to."""
        if len(self.centres_m) == 0:
            return
        gap = stroke_clearance(np.asarray(start_xy, float).reshape(2),
                               np.asarray(end_xy, float).reshape(2), self.centres_m)
        k = int(np.argmin(gap))
        if gap[k] < self.radius_m:
            name = self.labels[k] if k < len(self.labels) else f"object {k}"
            x, y = self.centres_m[k]
            raise PushRejected(
                f"push passes {gap[k]:.3f} m from keep-out {name} at ({x:.3f}, {y:.3f}) m; "
                f"it must keep {self.radius_m:.3f} m")


def shorten_strokes(starts: np.ndarray, ends: np.ndarray, centres: np.ndarray,
                    radius_m: float) -> np.ndarray:
    """Ends of the strokes cut where they would first come within `radius_m` of a centre, so a
    push toward a keep-out object stops at its radius instead of being thrown away.

    starts, ends: (..., 2); centres: (K, 2) -> ends (..., 2). A stroke that starts inside a
    radius is left as it is (no part of it is clear: the check refuses it).
    """
    s = np.asarray(starts, dtype=np.float64)
    e = np.asarray(ends, dtype=np.float64)
    d = e - s
    w = s[..., None, :] - np.asarray(centres, dtype=np.float64).reshape(-1, 2)  # (..., K, 2)
    a = (d * d).sum(-1)[..., None]
    b = 2 * (w * d[..., None, :]).sum(-1)
    c = (w * w).sum(-1) - radius_m**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    enters = (c >= 0) & (disc > 0) & (a > 0) & (t >= 0) & (t < 1)
    t = np.where(enters, t * (1 - 1e-6), 1.0).min(-1)  # just outside the first radius met
    t = np.where((c < 0).any(-1), 1.0, t)
    return s + t[..., None] * d
