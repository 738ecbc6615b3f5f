"""A push as the arm executes it: the finger-tip path of appendix A (above the start at a safe
height, down, the stroke at the table-contact height, up) and its joint-space solution.

The stroke is cut into `step_m` pieces and each waypoint's IK is seeded with the previous one's
solution, so the joint path follows the straight Cartesian stroke instead of jumping between IK
branches; a push is refused as a whole when any waypoint is out of reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .finger_ik import NOMINAL, FingerIK


@dataclass(frozen=True)
class PushPathConfig:
    contact_height_m: float = 0.005  # finger tip above the table while pushing (the sim cell's)
    safe_height_m: float = 0.12  # above the objects on the way to the start and away
    step_m: float = 0.01  # waypoint spacing along the stroke and the descents


class Unreachable(ValueError):
    """A waypoint of the push has no IK solution within tolerance."""


def tip_path(start_xy, end_xy, table_z: float, config: PushPathConfig) -> np.ndarray:
    """(W, 3) finger-tip waypoints in `base`: above the start, down, the stroke, up."""
    s, e = (np.asarray(v, dtype=np.float64).reshape(2) for v in (start_xy, end_xy))
    low, high = table_z + config.contact_height_m, table_z + config.safe_height_m

    def segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / config.step_m)))
        return a + (b - a) * np.linspace(0.0, 1.0, n + 1)[1:, None]

    above_start, at_start = np.array([*s, high]), np.array([*s, low])
    at_end, above_end = np.array([*e, low]), np.array([*e, high])
    return np.vstack([above_start[None], segment(above_start, at_start),
                      segment(at_start, at_end), segment(at_end, above_end)])


def solve_path(ik: FingerIK, waypoints: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
    """(W, 7) joint positions for the tip waypoints, each IK seeded with the one before."""
    q = NOMINAL if seed is None else np.asarray(seed, dtype=np.float64)
    out = []
    for i, p in enumerate(waypoints):
        result = ik.solve(p, q)
        if not result.reached:
            raise Unreachable(
                f"waypoint {i} of {len(waypoints)} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is "
                f"out of reach: the finger tip stays {result.position_error_m * 1000:.1f} mm "
                f"away, {np.degrees(result.axis_error_rad):.1f} deg from vertical"
            )
        q = result.q
        out.append(q)
    return np.array(out)
