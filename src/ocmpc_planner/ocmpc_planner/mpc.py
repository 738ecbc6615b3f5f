"""The MPC loop core (paper Fig. 2): plan with CEM over the forward model, execute the first push,
observe, re-estimate the state with the tracker (prediction -> correction), replan.

No rclpy and no simulator here: `ObjectCentricMPC` takes images and returns pushes, so the same object
runs inside the planner node and in in-process benchmarks. Locations are given only at the start and
for the goal (`start`); afterwards only images (`observe`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from ocmpc_perception.camera_model import CameraModel
from ocmpc_perception.correction_model import CorrectionModel
from ocmpc_perception.segmentation import SegmentationConfig, object_mask
from ocmpc_perception.tracker import ObjectTracker, TrackerConfig, TrackState

from .cem import CEMConfig, CEMResult, CrossEntropyPlanner
from .forward_model import ForwardModel, ObjectStates
from .push_envelope import PushEnvelope


@dataclass(frozen=True)
class MPCConfig:
    cem: CEMConfig = field(default_factory=CEMConfig)
    feature_weight: float = 100.0  # the paper's lambda
    centre_height_m: float = 0.035  # image centres are lifted to this plane above the table
    table_z: float = 0.0
    warm_start: bool = True
    finger_clearance_px: int = 2  # a first push may not start on an object (grown by this much)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)


def _to_image(rgb: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(rgb)).to(device).permute(2, 0, 1)[None].float() / 255.0


class ObjectCentricMPC:
    def __init__(self, model: ForwardModel, camera: CameraModel, envelope: PushEnvelope,
                 correction: CorrectionModel | None = None, config: MPCConfig | None = None, seed: int = 0,
                 tracker_config: TrackerConfig | None = None, device: str = "cpu") -> None:
        self.device = torch.device(device)
        model = model.to(self.device)
        if (camera.width, camera.height) != (model.config.image_size, model.config.image_size):
            camera = camera.resized(model.config.image_size, model.config.image_size)
        self.model, self.camera, self.envelope = model.eval(), camera, envelope
        self.config = config or MPCConfig()
        self.cem = CrossEntropyPlanner(envelope, self.config.cem, seed)
        self.tracker = ObjectTracker(correction, tracker_config or TrackerConfig(associate=False))
        self.goal: ObjectStates | None = None
        self.image: np.ndarray | None = None
        self.last: CEMResult | None = None

    # ---- geometry ------------------------------------------------------------------------------
    def pixels_to_metres(self, b_px: np.ndarray) -> np.ndarray:
        return self.camera.pixel_to_plane(np.asarray(b_px).reshape(-1, 2),
                                          self.config.table_z + self.config.centre_height_m)[:, :2]

    def pushes_to_pixels(self, pushes_m: torch.Tensor) -> torch.Tensor:
        """(..., 2, 2) metres on the table -> pixels (the action space the model was trained in)."""
        flat = pushes_m.reshape(-1, 2).double().numpy()
        pts = np.column_stack([flat, np.full(len(flat), self.config.table_z)])
        return torch.from_numpy(self.camera.project(pts)).float().reshape(pushes_m.shape).to(self.device)

    # ---- the loop ------------------------------------------------------------------------------
    @torch.no_grad()
    def start(self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray) -> None:
        """The known locations: the objects' centres now and in the goal image (same object order)."""
        centres_px, goal_px = np.asarray(centres_px, float), np.asarray(goal_px, float)
        if centres_px.shape != goal_px.shape:
            raise ValueError(f"goal has {len(goal_px)} object(s), the scene {len(centres_px)}")
        mask = torch.ones(1, len(goal_px), dtype=torch.bool, device=self.device)
        self.goal = self.model.encode(_to_image(goal_rgb, self.device),
                                      torch.from_numpy(goal_px).float()[None].to(self.device), mask)
        self.tracker.initialise(rgb, centres_px)
        self.image, self.last = rgb, None

    @torch.no_grad()
    def plan(self, batched: bool = True) -> tuple[np.ndarray, np.ndarray, CEMResult]:
        """Best next push ((2, 2) metres [start, end]), the predicted centres after it (px), the CEM record.

        `batched=False` rolls each sample out on its own (a plain Python loop): the benchmark's baseline.
        """
        if self.goal is None:
            raise RuntimeError("MPC.plan called before start")
        b = torch.from_numpy(self.tracker.b).float()[None].to(self.device)
        state = self.model.encode(_to_image(self.image, self.device), b,
                                  torch.ones(1, b.shape[1], dtype=torch.bool, device=self.device))
        goal, lam = self.goal, self.config.feature_weight
        occupied = self._occupancy(self.image)

        def cost(pushes_m: torch.Tensor) -> torch.Tensor:
            pushes_px = self.pushes_to_pixels(pushes_m)
            if batched:
                final = self.model.predict(state.expand(len(pushes_m)), pushes_px)[-1]
                c = ((final.b - goal.b) ** 2).sum((1, 2)) + lam * ((final.f - goal.f) ** 2).sum((1, 2))
            else:
                c = torch.empty(len(pushes_m), device=self.device)
                for i in range(len(pushes_m)):
                    f = self.model.predict(state, pushes_px[i:i + 1])[-1]
                    c[i] = ((f.b - goal.b) ** 2).sum() + lam * ((f.f - goal.f) ** 2).sum()
            # the executor cannot lower the finger onto an object: such first pushes do nothing
            u = pushes_px[:, 0, 0, 0].round().long().clamp(0, occupied.shape[1] - 1)
            v = pushes_px[:, 0, 0, 1].round().long().clamp(0, occupied.shape[0] - 1)
            return torch.where(occupied[v.cpu(), u.cpu()].to(self.device), torch.full_like(c, float("inf")), c).cpu()

        mean = self.cem.warm_start(self.last) if (self.last is not None and self.config.warm_start) else None
        anchors = self.pixels_to_metres(self.tracker.b)
        result = self.cem.plan(cost, anchors=anchors, mean=mean)
        self.last = result
        push = result.actions[0]
        predicted = self.model.step(state, self.pushes_to_pixels(torch.from_numpy(push).float())[None]).b[0].cpu().numpy()
        return push, predicted, result

    def _occupancy(self, rgb: np.ndarray) -> torch.Tensor:
        import cv2

        mask = object_mask(rgb, self.config.segmentation).astype(np.uint8)
        r = self.config.finger_clearance_px
        if r > 0:
            mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        return torch.from_numpy(mask.astype(bool))

    def observe(self, rgb: np.ndarray, predicted_px: np.ndarray | None,
                detections_px: np.ndarray | None = None) -> TrackState:
        """The image after the executed push: the state is the corrected prediction."""
        state = self.tracker.update(rgb, predicted_px, detections_px)
        self.image = rgb
        return state

    def set_observation(self, rgb: np.ndarray, centres_px: np.ndarray) -> None:
        """Use an external tracker's estimate (the tracker node) instead of the built-in one."""
        centres_px = np.asarray(centres_px, dtype=np.float64).reshape(-1, 2)
        if self.tracker.b is not None and centres_px.shape != self.tracker.b.shape:
            raise ValueError(f"observation has {len(centres_px)} object(s), the plan {len(self.tracker.b)}")
        self.tracker.b, self.image = centres_px.copy(), rgb

    def goal_pixels(self) -> np.ndarray:
        return self.goal.b[0].cpu().numpy()
