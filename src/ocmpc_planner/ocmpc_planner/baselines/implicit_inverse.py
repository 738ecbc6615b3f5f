"""The Imp-Inv baseline's controller: the inverse head of an implicit model, applied greedily.

Each step: push = I(E(current frame), E(goal frame)) (Agrawal et al. 2016; the paper's appendix
B), mapped from pixels onto the table and clipped into the push envelope. No search, no horizon,
no object locations; it cannot say when it is done. A start on an object (which the executor
would refuse, forever, since nothing would change) is moved back along the push until free.
"""

from __future__ import annotations

import numpy as np
import torch

from ocmpc_core.image_tensor import rgb_to_tensor

from ..frame_controller import FrameController

BACK_OFF_M = 0.005  # step of moving a blocked start back along the push
BACK_OFF_STEPS = 10


class ImplicitInverse(FrameController):
    goal: torch.Tensor | None = None

    @torch.no_grad()
    def start(self, rgb: np.ndarray, centres_px, goal_rgb: np.ndarray, goal_px) -> None:
        """Locations are accepted for interface parity and not used: this model has none."""
        self.goal = self.model.encode(rgb_to_tensor(goal_rgb, self.device))
        self.image = rgb

    def estimated_xy_m(self) -> None:
        return None

    def estimated_distances_m(self) -> None:
        return None

    @torch.no_grad()
    def plan(self) -> tuple[np.ndarray, None, None]:
        if self.goal is None:
            raise RuntimeError("ImplicitInverse.plan called before start")
        g = self.model.encode(rgb_to_tensor(self.image, self.device))
        push_px = self.model.infer_push(g, self.goal)[0].cpu().numpy().astype(np.float64)
        table = self.camera.pixel_to_plane(push_px, self.config.table_z)[:, :2]
        start, end = self.envelope.clip(table[0], table[1])
        occupied = self.occupied().numpy()
        back = (start - end) / max(np.linalg.norm(start - end), 1e-9)
        for _ in range(BACK_OFF_STEPS):
            u, v = np.rint(self.camera.project([[*start, self.config.table_z]])[0]).astype(int)
            inside = 0 <= v < occupied.shape[0] and 0 <= u < occupied.shape[1]
            if not (inside and occupied[v, u]):
                break
            start, end = self.envelope.clip(start + back * BACK_OFF_M, end)
        return np.stack([start, end]), None, None

    def observe(self, rgb: np.ndarray, predicted_px: None = None,
                detections_px: None = None) -> None:
        self.image = rgb
