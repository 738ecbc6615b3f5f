"""The Flow / Flow-GT baselines' controller: CEM over push sequences, the cost the designated
pixels' distance to their goals.

The state is the latest image and one probability map per object (the designated pixels, started
as Gaussians at the known initial centres). A sample's cost is sum_h sum_n ||E[P_n^h] - g_n||^2
(or the final step's only, `horizon_cost`), the maps moved by the model's predicted
transformations, each frame predicted from the last. After a push the maps are moved by the
transformation predicted for it on the image it was planned on, and the new image is taken as
it is: locations are never re-detected, as in Ebert et al. (the ocmpc family re-centres them
with its correction model instead). Pushes starting on an object are excluded as for ocmpc.
"""

from __future__ import annotations

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_models.flow_model import FlowModel

from ..cem import CEMResult
from ..frame_controller import FrameCEMController
from ..mpc import MPCConfig


class FlowMPC(FrameCEMController):
    def __init__(self, model: FlowModel, camera: CameraModel, envelope: PushEnvelope,
                 config: MPCConfig | None = None, seed: int = 0, device: str = "cpu") -> None:
        super().__init__(model, camera, envelope, config, seed, device)
        self.maps: torch.Tensor | None = None  # (1, N, s, s) the designated pixels
        self.goal_px: torch.Tensor | None = None  # (1, N, 2)
        self.pending: torch.Tensor | None = None  # the maps after the planned push

    @torch.no_grad()
    def start(self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray,
              goal_px: np.ndarray) -> None:
        centres_px, goal_px = np.asarray(centres_px, float), np.asarray(goal_px, float)
        if centres_px.shape != goal_px.shape:
            raise ValueError(f"goal has {len(goal_px)} object(s), the scene {len(centres_px)}")
        self.goal_px = torch.from_numpy(goal_px).float()[None].to(self.device)
        self.set_observation(rgb, centres_px)

    @torch.no_grad()
    def set_observation(self, rgb: np.ndarray, centres_px: np.ndarray) -> None:
        """Designated pixels (re)started at known centres."""
        b = torch.from_numpy(np.asarray(centres_px, float)).float()[None].to(self.device)
        self.maps = self.model.gaussian_maps(b, self.model.config.location_sigma_px)
        self.image, self.last, self.pending = rgb, None, None

    def _estimate_px(self) -> np.ndarray:
        return self.model.expected_px(self.maps)[0].cpu().numpy()

    def estimated_xy_m(self) -> np.ndarray:
        return self.plane.pixels_to_metres(self._estimate_px())

    def estimated_distances_m(self) -> np.ndarray:
        goal = self.plane.pixels_to_metres(self.goal_px[0].cpu().numpy())
        return np.linalg.norm(self.estimated_xy_m() - goal, axis=1)

    @torch.no_grad()
    def plan(self) -> tuple[np.ndarray, np.ndarray, CEMResult]:
        if self.maps is None:
            raise RuntimeError("FlowMPC.plan called before start")
        image = rgb_to_tensor(self.image, self.device)
        final_only = self.config.horizon_cost == "final"

        def cost(pushes_px: torch.Tensor) -> torch.Tensor:
            n = len(pushes_px)
            located, _ = self.model.track(image.expand(n, -1, -1, -1), None, pushes_px,
                                          self.maps.expand(n, -1, -1, -1))
            steps = located[-1:] if final_only else located
            return sum(((b - self.goal_px) ** 2).sum((1, 2)) for b in steps)

        result = self.search(cost, anchors=self.estimated_xy_m())
        push_px = self.plane.pushes_to_pixels(torch.from_numpy(result.actions[:1]).float()[None],
                                              self.device)
        located, self.pending = self.model.track(image, None, push_px, self.maps)
        return result.actions[0], located[0][0].cpu().numpy(), result

    @torch.no_grad()
    def observe(self, rgb: np.ndarray, predicted_px: np.ndarray | None = None,
                detections_px: np.ndarray | None = None) -> None:
        """The image after the push: the designated pixels move as predicted for it (they stay
        when no prediction is given: the push was not executed); detections are not used."""
        if predicted_px is not None and self.pending is not None:
            self.maps = self.pending
        self.image, self.pending = rgb, None
