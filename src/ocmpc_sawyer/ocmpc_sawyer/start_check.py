"""Does the finger land on an object at a push's start? Asked of the depth camera, as a real cell
must (the simulated finger asks MuJoCo's contacts instead).

The depth pixels around the start are lifted to 3-D in `base` (so an object standing between the
camera and the start does not count: only points whose own xy lies within the finger's footprint
do), and the start is refused when enough of those points stand above the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocmpc_core.camera_model import CameraModel


@dataclass(frozen=True)
class StartCheckConfig:
    radius_m: float = 0.015  # the finger's radius (1 cm) and a margin
    height_m: float = 0.015  # a point this far above the table is an object (Kinect noise: mm)
    min_share: float = 0.2  # refused when this share of the footprint's points stand above it
    min_points: int = 5  # fewer valid depth points in the footprint: the start cannot be judged

    def __post_init__(self) -> None:
        if self.radius_m <= 0 or self.height_m <= 0 or not 0 < self.min_share <= 1:
            raise ValueError(f"start check needs radius_m, height_m > 0 and min_share in (0, 1], "
                             f"got {self}")


class StartOnObject(ValueError):
    """The push's start lies on an object (nothing was sent to the arm)."""


class StartUnknown(ValueError):
    """The depth frame cannot say whether the start is free (nothing was sent to the arm)."""


def occupied_share(depth_m: np.ndarray, camera: CameraModel, table_z: float, start_xy,
                   config: StartCheckConfig = StartCheckConfig()) -> float:
    """Share of the depth points inside the finger's footprint at `start_xy` that stand more
    than `height_m` above the table. Raises StartUnknown when fewer than `min_points` are valid."""
    if depth_m.shape != (camera.height, camera.width):
        raise StartUnknown(f"depth frame {depth_m.shape[1]}x{depth_m.shape[0]} does not match its "
                           f"camera info {camera.width}x{camera.height}")
    x, y = (float(v) for v in start_xy)
    r = config.radius_m
    # the image box that sees the footprint, from the table up to well above any object
    corners = [(x + dx, y + dy, table_z + z) for dx in (-r, r) for dy in (-r, r)
               for z in (0.0, 0.15)]
    uv = camera.project(corners)
    if not np.isfinite(uv).all():
        raise StartUnknown("the push start is behind the camera")
    u0, v0 = np.floor(uv.min(0)).astype(int)
    u1, v1 = np.ceil(uv.max(0)).astype(int)
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, camera.width - 1), min(v1, camera.height - 1)
    if u0 > u1 or v0 > v1:
        raise StartUnknown(f"the push start ({x:.3f}, {y:.3f}) is outside the camera's view")
    uu, vv = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    px = np.column_stack([uu.ravel(), vv.ravel()]).astype(np.float64)
    points = camera.pixel_depth_to_base(px, depth_m[vv.ravel(), uu.ravel()])
    points = points[np.isfinite(points).all(1)]
    inside = np.hypot(points[:, 0] - x, points[:, 1] - y) <= r
    if inside.sum() < config.min_points:
        raise StartUnknown(f"only {int(inside.sum())} valid depth points around the push start "
                           f"({x:.3f}, {y:.3f})")
    return float((points[inside, 2] > table_z + config.height_m).mean())


def check_start(depth_m: np.ndarray, camera: CameraModel, table_z: float, start_xy,
                config: StartCheckConfig = StartCheckConfig()) -> None:
    """Raises StartOnObject (or StartUnknown) unless the finger can be lowered at `start_xy`."""
    share = occupied_share(depth_m, camera, table_z, start_xy, config)
    if share >= config.min_share:
        raise StartOnObject(
            f"push start ({start_xy[0]:.3f}, {start_xy[1]:.3f}) lies on an object ({share:.0%} "
            f"of the depth points within {config.radius_m * 1000:.0f} mm stand more than "
            f"{config.height_m * 1000:.0f} mm above the table); finger not lowered")
