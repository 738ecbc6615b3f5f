"""The Imp-Plan baseline's controller: CEM over push sequences in the implicit frame-feature space.

Cost = sum_h ||g^h - g^goal||^2 with g = E(frame) and g^h the feature after h predicted pushes,
summed over the horizon as ocmpc's distances are (`horizon_cost` "final": the last step's only,
which does not care whether the push that helps comes first or last, so a first push that
touches nothing costs the same). There are no object locations in this model: the state is the
latest image's feature (re-encoded after every push, so the loop is closed by construction), CEM
samples starts over the whole table (no anchors), and it cannot say when it is done. First pushes
that would start on an object are excluded as for ocmpc.
"""

from __future__ import annotations

import numpy as np
import torch

from ocmpc_core.image_tensor import rgb_to_tensor

from ..cem import CEMConfig, CEMResult
from ..frame_controller import FrameCEMController


class ImplicitMPC(FrameCEMController):
    goal: torch.Tensor | None = None

    @torch.no_grad()
    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> None:
        """Locations are accepted for interface parity and not used: this model has none."""
        self.goal = self.model.encode(rgb_to_tensor(goal_rgb, self.device))
        self.image, self.last = rgb, None

    def estimated_xy_m(self) -> None:
        return None

    def estimated_distances_m(self) -> None:
        return None

    @torch.no_grad()
    def plan(self) -> tuple[np.ndarray, None, CEMResult]:
        if self.goal is None:
            raise RuntimeError("ImplicitMPC.plan called before start")
        g = self.model.encode(rgb_to_tensor(self.image, self.device))
        final_only = self.config.horizon_cost == "final"

        def cost(pushes_px: torch.Tensor) -> torch.Tensor:
            predicted = self.model.predict(g.expand(len(pushes_px), -1), pushes_px)
            steps = predicted[-1:] if final_only else predicted
            return sum(((p - self.goal) ** 2).sum(-1) for p in steps)

        result = self.search(cost)
        return result.actions[0], None, result

    def observe(
        self, rgb: np.ndarray, predicted_px: None = None, detections_px: None = None
    ) -> None:
        self.image = rgb


__all__ = ["CEMConfig", "ImplicitMPC"]
