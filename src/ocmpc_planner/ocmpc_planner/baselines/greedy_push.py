"""The paper's Analytic baseline as a controller: greedily push the farthest object straight toward
its goal, through its centre, assuming the naive dynamics (the pushed object moves with the
gripper).

Same interface as `ObjectCentricMPC` (start / plan / observe / set_observation), so the
benchmark and the graph can swap it in. Without an oracle its state is the naive prediction
re-centred on each new image by the same tracker (correction model C) as ocmpc; with
`set_observation` it gets true centres. The push starts just off the object (the first pixel
behind the centre that the dilated object mask leaves free), so the finger can be lowered, and
is as long as the remaining distance plus that stand-off, up to the envelope's maximum.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.keep_out import KeepOut
from ocmpc_core.model_view import require_view_camera
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_models.analytic_model import AnalyticModel
from ocmpc_models.correction_model import CorrectionModel
from ocmpc_perception.segmentation import SegmentationConfig
from ocmpc_perception.tracker import ObjectTracker, TrackerConfig

from ..table_plane import TablePlane, occupancy
from ..tracked_state import TrackedState


@dataclass(frozen=True)
class GreedyPushConfig:
    centre_height_m: float = 0.035
    table_z: float = 0.0
    # one more than the MPC's: a greedy start has no cost to fall back on
    finger_clearance_px: int = 3
    standoff_step_m: float = 0.002  # resolution of the search for a free start behind the object
    max_standoff_m: float = 0.15
    # objects not to touch (indices in the goal's order): never pushed themselves, and a push
    # toward another object's goal that passes within the radius of one is not made
    keep_out: tuple[int, ...] = ()
    keep_out_radius_m: float = 0.07
    # a push that left its object in place starts this much farther back next time
    backoff_m: float = 0.005
    max_backoff_m: float = 0.03
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)


class GreedyPushPlanner(TrackedState):
    def __init__(
        self,
        camera: CameraModel,
        envelope: PushEnvelope,
        correction: CorrectionModel | None = None,
        config: GreedyPushConfig | None = None,
        image_size: int = 128,
    ) -> None:
        require_view_camera(camera, image_size)
        self.camera, self.envelope = camera, envelope
        self.config = c = config or GreedyPushConfig()
        self.plane = TablePlane(camera, c.centre_height_m, c.table_z)
        self.dynamics = AnalyticModel()
        self.tracker = ObjectTracker(correction, TrackerConfig(associate=False))
        self.goal_px: np.ndarray | None = None
        self.image: np.ndarray | None = None
        # (pushed object, its estimate before the push)
        self._last: tuple[int, np.ndarray] | None = None

    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> None:
        centres_px, goal_px = np.asarray(centres_px, float), np.asarray(goal_px, float)
        if centres_px.shape != goal_px.shape:
            raise ValueError(f"goal has {len(goal_px)} object(s), the scene {len(centres_px)}")
        self.goal_px, self._last = goal_px, None
        self._backoff = np.zeros(len(goal_px))
        self.tracker.initialise(rgb, centres_px)
        self.image = rgb

    def pixels_to_metres(self, pixels: np.ndarray) -> np.ndarray:
        return self.plane.pixels_to_metres(pixels)

    def estimated_distances_m(self) -> np.ndarray:
        p = self.plane
        return np.linalg.norm(
            p.pixels_to_metres(self.tracker.b) - p.pixels_to_metres(self.goal_px), axis=1
        )

    def plan(self) -> tuple[np.ndarray, np.ndarray, None]:
        """Next push ((2, 2) metres [start, end]) and the naive prediction of the centres after it
        (px).
        """
        if self.goal_px is None:
            raise RuntimeError("GreedyPushPlanner.plan called before start")
        c, p = self.config, self.plane
        xy, goal = p.pixels_to_metres(self.tracker.b), p.pixels_to_metres(self.goal_px)
        gap = goal - xy
        keep = [int(k) for k in c.keep_out]
        order = [int(i) for i in np.argsort(-np.linalg.norm(gap, axis=1)) if int(i) not in keep]
        if not order:
            raise RuntimeError("every object is a keep-out object: nothing to push")
        if (
            self._last is not None
            and np.linalg.norm(self.tracker.b[self._last[0]] - self._last[1]) < 0.5
        ):
            # the last push left its object in place: the finger was refused (start on the object)
            # or the
            # object is blocked. Start farther back next time, and try another object first if
            # there is one.
            j = self._last[0]
            self._backoff[j] = min(self._backoff[j] + c.backoff_m, c.max_backoff_m)
            if len(order) > 1:
                order.remove(j)
        elif self._last is not None:
            self._backoff[self._last[0]] = 0.0
        keep_out = KeepOut(xy[keep], c.keep_out_radius_m, tuple(f"object {k}" for k in keep))
        occupied = occupancy(self.image, c.segmentation, c.finger_clearance_px).numpy()
        for k in order:  # the farthest object whose straight push keeps clear
            push = self._push_toward_goal(k, xy, gap, occupied)
            if keep_out.clear(push[0], push[1]):
                break
        else:
            raise RuntimeError("no greedy push keeps clear of the keep-out objects")
        self._last = (k, self.tracker.b[k].copy())
        push_px = p.pushes_to_pixels(torch.from_numpy(push)[None])[0]
        b = torch.from_numpy(self.tracker.b).float()[None]
        predicted = self.dynamics.step_b(
            b, torch.ones(1, len(xy), dtype=torch.bool), push_px[None]
        )[0].numpy()
        return push, predicted, None

    def _push_toward_goal(self, k: int, xy: np.ndarray, gap: np.ndarray,
                          occupied: np.ndarray) -> np.ndarray:
        """(2, 2) metres: object k's push, from just off it, through its centre to its goal."""
        c = self.config
        remaining = float(np.linalg.norm(gap[k]))
        direction = gap[k] / max(remaining, 1e-9)
        standoff = c.max_standoff_m
        for s in np.arange(0.0, c.max_standoff_m, c.standoff_step_m):
            u, v = np.round(
                self.camera.project(np.array([[*(xy[k] - s * direction), c.table_z]]))[0]
            ).astype(int)
            inside = 0 <= u < occupied.shape[1] and 0 <= v < occupied.shape[0]
            if not inside or not occupied[v, u]:
                standoff = s + c.standoff_step_m
                break
        standoff += self._backoff[k]
        start = xy[k] - standoff * direction
        end = start + direction * (standoff + remaining)
        start, end = self.envelope.clip(start, end)
        return np.stack([start, end])
