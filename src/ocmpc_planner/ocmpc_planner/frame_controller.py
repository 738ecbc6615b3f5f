"""What the image-level baselines' controllers (Imp-Plan, Imp-Inv, Flow) share.

Each holds one model over the models' view camera on a torch device, the table plane that maps
pushes between metres and view pixels, and the latest image. `FrameCEMController` adds the CEM
search with warm starts in which a first push that would start on an object (the executor would
refuse it) costs infinity, as for ocmpc.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.model_view import require_view_camera
from ocmpc_core.push_envelope import PushEnvelope

from .cem import CEMResult, CrossEntropyPlanner
from .mpc import MPCConfig
from .table_plane import TablePlane, cost_unless_blocked, occupancy, starts_on_objects


class FrameController:
    def __init__(self, model: torch.nn.Module, camera: CameraModel, envelope: PushEnvelope,
                 config: MPCConfig | None = None, device: str = "cpu") -> None:
        require_view_camera(camera, model.config.image_size)
        self.device = torch.device(device)
        self.model, self.camera, self.envelope = model.to(self.device).eval(), camera, envelope
        self.config = config or MPCConfig()
        self.plane = TablePlane(camera, self.config.centre_height_m, self.config.table_z)
        self.image: np.ndarray | None = None

    def pixels_to_metres(self, pixels: np.ndarray) -> np.ndarray:
        return self.plane.pixels_to_metres(pixels)

    def occupied(self) -> torch.Tensor:
        """(H, W) bool: the latest image's object pixels, grown by the finger's radius."""
        return occupancy(self.image, self.config.segmentation, self.config.finger_clearance_px)


class FrameCEMController(FrameController):
    def __init__(self, model: torch.nn.Module, camera: CameraModel, envelope: PushEnvelope,
                 config: MPCConfig | None = None, seed: int = 0, device: str = "cpu") -> None:
        super().__init__(model, camera, envelope, config, device)
        self.cem = CrossEntropyPlanner(envelope, self.config.cem, seed)
        self.last: CEMResult | None = None

    def search(self, cost_px: Callable[[torch.Tensor], torch.Tensor],
               anchors: np.ndarray | None = None) -> CEMResult:
        """CEM over push sequences; `cost_px` maps (S, H, 2, 2) view-pixel pushes on the device
        to (S,) costs. Warm-started from the last plan when the config says so."""
        occupied = self.occupied()

        def cost(pushes_m: torch.Tensor) -> torch.Tensor:
            pushes_px = self.plane.pushes_to_pixels(pushes_m, self.device)
            return cost_unless_blocked(starts_on_objects(occupied, pushes_px), cost_px, pushes_px)

        mean = (self.cem.warm_start(self.last)
                if (self.last is not None and self.config.warm_start) else None)
        self.last = self.cem.plan(cost, anchors=anchors, mean=mean)
        return self.last
