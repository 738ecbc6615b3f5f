"""The Imp-Plan baseline's controller: CEM over push sequences in the implicit frame-feature space.

Cost = ||g^H - g^goal||^2 with g = E(frame) and g^H the feature after H predicted pushes. There
are no object locations in this model: the state is the latest image's feature (it is re-encoded
after every push, so the loop is closed by construction), CEM samples starts over the whole
table (no anchors), and it cannot say when it is done. First pushes that would start on an
object are excluded as for ocmpc.
"""

from __future__ import annotations

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_core.model_view import require_view_camera
from ocmpc_core.push_envelope import PushEnvelope

from .cem import CEMConfig, CEMResult, CrossEntropyPlanner
from .implicit_model import ImplicitForwardModel
from .mpc import MPCConfig
from .table_plane import TablePlane, occupancy, starts_on_objects


class ImplicitMPC:
    def __init__(
        self,
        model: ImplicitForwardModel,
        camera: CameraModel,
        envelope: PushEnvelope,
        config: MPCConfig | None = None,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        self.device = torch.device(device)
        size = model.config.image_size
        require_view_camera(camera, size)
        self.model, self.envelope = model.to(self.device).eval(), envelope
        self.config = config or MPCConfig()
        self.plane = TablePlane(camera, self.config.centre_height_m, self.config.table_z)
        self.cem = CrossEntropyPlanner(envelope, self.config.cem, seed)
        self.goal: torch.Tensor | None = None
        self.image: np.ndarray | None = None
        self.last: CEMResult | None = None

    @torch.no_grad()
    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> None:
        """Locations are accepted for interface parity and not used: this model has none."""
        self.goal = self.model.encode(rgb_to_tensor(goal_rgb, self.device))
        self.image, self.last = rgb, None

    def estimated_xy_m(self) -> None:
        return None

    def pixels_to_metres(self, pixels: np.ndarray) -> np.ndarray:
        return self.plane.pixels_to_metres(pixels)

    def estimated_distances_m(self) -> None:
        return None

    @torch.no_grad()
    def plan(self) -> tuple[np.ndarray, None, CEMResult]:
        if self.goal is None:
            raise RuntimeError("ImplicitMPC.plan called before start")
        g = self.model.encode(rgb_to_tensor(self.image, self.device))
        occupied = occupancy(self.image, self.config.segmentation, self.config.finger_clearance_px)

        def cost(pushes_m: torch.Tensor) -> torch.Tensor:
            pushes_px = self.plane.pushes_to_pixels(pushes_m, self.device)
            final = self.model.predict(g.expand(len(pushes_m), -1), pushes_px)[-1]
            c = ((final - self.goal) ** 2).sum(-1)
            blocked = starts_on_objects(occupied, pushes_px).to(self.device)
            return torch.where(blocked, torch.full_like(c, float("inf")), c).cpu()

        mean = (
            self.cem.warm_start(self.last)
            if (self.last is not None and self.config.warm_start)
            else None
        )
        self.last = self.cem.plan(cost, anchors=None, mean=mean)
        return self.last.actions[0], None, self.last

    def observe(
        self, rgb: np.ndarray, predicted_px: None = None, detections_px: None = None
    ) -> None:
        self.image = rgb


__all__ = ["CEMConfig", "ImplicitMPC"]
