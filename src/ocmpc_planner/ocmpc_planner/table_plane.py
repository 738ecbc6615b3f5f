"""Image <-> table geometry shared by every planner: where centres are, where pushes go, where the
finger may not be lowered.

Object centres live in pixels (the models' space) and are lifted to a plane `centre_height_m` above
the table; pushes are strokes on the table plane (z = table_z). `occupancy` marks pixels covered by
an object (grown by the finger's clearance): a push may not start there, the executor refuses it.
`starts_on_objects` finds the sampled sequences that would; `cost_unless_blocked` scores the rest.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_perception.segmentation import SegmentationConfig, object_mask

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TablePlane:
    camera: CameraModel
    centre_height_m: float = 0.035
    table_z: float = 0.0

    def pixels_to_metres(self, b_px: np.ndarray) -> np.ndarray:
        """(N, 2) centre pixels -> (N, 2) x, y metres (base)."""
        return self.camera.pixel_to_plane(
            np.asarray(b_px, dtype=np.float64).reshape(-1, 2), self.table_z + self.centre_height_m
        )[:, :2]

    def metres_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) centres in metres -> pixels (the inverse of `pixels_to_metres`)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self.camera.project(
            np.column_stack([xy, np.full(len(xy), self.table_z + self.centre_height_m)])
        )

    @cached_property
    def _homography_t(self) -> torch.Tensor:
        """Computed once: a plan projects its samples through it every CEM iteration."""
        return torch.from_numpy(self.camera.plane_homography(self.table_z).T.copy()).float()

    def homography(self, device: torch.device | str = "cpu") -> torch.Tensor:
        """The table plane's homography, transposed for `table_to_pixels`."""
        return self._homography_t.to(device)

    def pushes_to_pixels(
        self, pushes_m: torch.Tensor, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """(..., 2, 2) metres on the table -> pixels (the action space the models were trained
        in).
        """
        return table_to_pixels(pushes_m.float().to(device), self.homography(device))


def table_to_pixels(points_m: torch.Tensor, homography_t: torch.Tensor) -> torch.Tensor:
    """(..., 2) points on the table (metres) -> pixels, given `TablePlane.homography()`."""
    p = torch.cat([points_m, torch.ones_like(points_m[..., :1])], -1) @ homography_t
    return p[..., :2] / p[..., 2:]


def occupancy(rgb: np.ndarray, config: SegmentationConfig, clearance_px: int) -> torch.Tensor:
    """(H, W) bool: object pixels of `rgb`, dilated by `clearance_px` (the finger's radius)."""
    mask = object_mask(rgb, config).astype(np.uint8)
    if clearance_px > 0:
        r = clearance_px
        mask = cv2.dilate(
            mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        )
    return torch.from_numpy(mask.astype(bool))


def object_radii_px(mask: np.ndarray, centres_px: np.ndarray) -> np.ndarray:
    """(N,) each object's extent in pixels: the farthest pixel of its blob in `mask` (H, W) from
    its centre. A blob holding several centres (objects that touch) is split between them by
    nearness; 0 for a centre on no blob and with no pixels nearer to it."""
    centres = np.asarray(centres_px, dtype=np.float64).reshape(-1, 2)
    radii = np.zeros(len(centres))
    count, labels = cv2.connectedComponents(np.asarray(mask, dtype=np.uint8))
    v, u = np.nonzero(labels)
    if len(u) == 0 or len(centres) == 0:
        return radii
    pixels, blob = np.column_stack([u, v]).astype(np.float64), labels[v, u]
    d = np.linalg.norm(pixels[:, None, :] - centres[None], axis=2)  # (P, N)
    h, w = labels.shape
    iu = np.clip(np.round(centres[:, 0]).astype(int), 0, w - 1)
    iv = np.clip(np.round(centres[:, 1]).astype(int), 0, h - 1)
    own = labels[iv, iu]  # the blob under each centre (0: none)
    for i in range(len(centres)):
        if own[i] == 0:  # off every blob (a centre a little off its object): its nearest pixels
            mine = d[:, i][d.argmin(1) == i]
        else:
            shared = np.flatnonzero(own == own[i])
            in_blob = blob == own[i]
            nearest = shared[d[in_blob][:, shared].argmin(1)]
            mine = d[in_blob, i][nearest == i]
        radii[i] = mine.max() if len(mine) else 0.0
    return radii


def object_extents_px(scene_mask: np.ndarray, scene_px: np.ndarray, goal_mask: np.ndarray,
                      goal_px: np.ndarray) -> np.ndarray:
    """(N,) each object's extent (px) from two views of the same objects (the scene and the goal
    image): the smaller where both show it (objects that touch in one are split between their
    centres, which overstates the smaller one), the one that shows it, else the largest extent
    found (an object the segmentation missed twice is taken as big as the biggest, with a
    warning: the tool term then plans around a guess)."""
    scene, goal = object_radii_px(scene_mask, scene_px), object_radii_px(goal_mask, goal_px)
    radii = np.where((scene > 0) & (goal > 0), np.minimum(scene, goal), np.maximum(scene, goal))
    missed, largest = np.flatnonzero(radii == 0), radii.max(initial=0.0)
    if len(missed):
        _log.warning("object(s) %s are on no segmented pixels in the scene nor in the goal image: "
                     "their extent is taken as the largest found, %.1f px", missed.tolist(),
                     largest)
    return np.where(radii > 0, radii, largest)


def starts_on_objects(occupied: torch.Tensor, pushes_px: torch.Tensor) -> torch.Tensor:
    """(S,) bool: whether the first push of each (S, H, 2, 2) pixel sequence starts on an occupied
    pixel.
    """
    u = pushes_px[:, 0, 0, 0].round().long().clamp(0, occupied.shape[1] - 1).cpu()
    v = pushes_px[:, 0, 0, 1].round().long().clamp(0, occupied.shape[0] - 1).cpu()
    return occupied[v, u]


def rolled_out(blocked: torch.Tensor) -> torch.Tensor:
    """The rows of a CEM batch to roll out: those not `blocked` (S,), and blocked ones up to two
    where fewer are left (a batch of one or none is a shape of its own, which a compiled rollout
    would compile again for in the middle of a plan)."""
    least = min(2, len(blocked))
    rows = torch.nonzero(~blocked).squeeze(1)
    if len(rows) >= least:
        return rows
    return torch.sort(torch.cat([rows, torch.nonzero(blocked).squeeze(1)])[:least]).values


def cost_unless_blocked(blocked: torch.Tensor, score: Callable[[torch.Tensor], torch.Tensor],
                        pushes: torch.Tensor) -> torch.Tensor:
    """(S,) costs on the CPU: inf for the `blocked` sequences (their first push starts on an
    object, so the executor would do nothing), `score` of the others, given as one batch of the
    `rolled_out` rows of `pushes`: the blocked ones are never rolled out (a third of a plan)."""
    rows = rolled_out(blocked)
    costs = torch.full(blocked.shape, float("inf"))
    costs[rows] = torch.where(blocked[rows], float("inf"), score(pushes[rows]).cpu())
    return costs
