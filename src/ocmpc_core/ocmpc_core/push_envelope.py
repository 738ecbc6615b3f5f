"""The one push-envelope check: what any executor (sim or a real Sawyer) may be asked to do.

A push is a straight finger stroke at table height from `start` to `end` (x, y in metres, `base`
frame). It is allowed only if both ends are finite, lie inside the table workspace rectangle,
and the stroke is no longer than `max_length_m`. The planner samples inside the same envelope,
so a planned push is never refused; anything else (a typo, a NaN, a stale config) is refused
before it moves.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


class PushRejected(ValueError):
    """A push outside the envelope; the message names which limit it breaks and by how much."""


@dataclass(frozen=True)
class PushEnvelope:
    """Workspace rectangle [x_min, x_max] x [y_min, y_max] (metres, `base`) and the longest
    push.
    """

    x_min: float = 0.43
    x_max: float = 0.87
    y_min: float = -0.22
    y_max: float = 0.22
    max_length_m: float = 0.05

    def __post_init__(self) -> None:
        values = asdict(self)
        if not all(np.isfinite(v) for v in values.values()):
            raise ValueError(f"push envelope has non-finite limits: {values}")
        if self.x_min >= self.x_max or self.y_min >= self.y_max:
            raise ValueError(
                f"push envelope is empty: x [{self.x_min}, {self.x_max}], "
                f"y [{self.y_min}, {self.y_max}]"
            )
        if self.max_length_m <= 0:
            raise ValueError(f"max_length_m must be positive, got {self.max_length_m}")

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.x_min + self.x_max) / 2, (self.y_min + self.y_max) / 2])

    def contains(self, xy: np.ndarray | list) -> bool:
        x, y = np.asarray(xy, dtype=np.float64)
        return bool(self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max)

    def check(
        self, start_xy: np.ndarray | list, end_xy: np.ndarray | list
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return (start, end) as float arrays, or raise PushRejected naming the broken limit."""
        points = {}
        for name, value in (("start", start_xy), ("end", end_xy)):
            p = np.asarray(value, dtype=np.float64).reshape(-1)
            if p.shape != (2,):
                raise PushRejected(f"push {name} must be (x, y), got {np.shape(value)}")
            if not np.all(np.isfinite(p)):
                raise PushRejected(f"push {name} is not finite: {p.tolist()}")
            if not self.contains(p):
                raise PushRejected(
                    f"push {name} ({p[0]:.3f}, {p[1]:.3f}) m is outside the workspace "
                    f"x [{self.x_min:.3f}, {self.x_max:.3f}], y [{self.y_min:.3f}, "
                    f"{self.y_max:.3f}]"
                )
            points[name] = p
        length = float(np.linalg.norm(points["end"] - points["start"]))
        if length > self.max_length_m + 1e-9:
            raise PushRejected(
                f"push length {length:.3f} m exceeds the maximum {self.max_length_m:.3f} m"
            )
        return points["start"], points["end"]

    def clip(self, start_xy: np.ndarray, end_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (start, end) batches (..., 2) into the envelope: clamp both, then shorten the
        stroke.

        Used by samplers; a clipped push always passes `check`.
        """
        lo = np.array([self.x_min, self.y_min])
        hi = np.array([self.x_max, self.y_max])
        start = np.clip(np.asarray(start_xy, dtype=np.float64), lo, hi)
        delta = np.asarray(end_xy, dtype=np.float64) - start
        length = np.linalg.norm(delta, axis=-1, keepdims=True)
        scale = np.minimum(1.0, self.max_length_m * (1 - 1e-9) / np.maximum(length, 1e-12))
        end = np.clip(start + delta * scale, lo, hi)
        return start, end
