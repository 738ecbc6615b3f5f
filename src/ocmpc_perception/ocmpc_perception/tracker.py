"""Keep each object's identity and image-space centre across pushes (paper section 3.4, closed
loop).

Per new image: start from the planner's prediction (or the last estimate), re-centre it with the
correction model C against each object's first-frame appearance, then optionally snap to a
detection within `gate_px` (identity kept by appearance upstream, distance here). Objects that
are not seen keep their estimate and say why: an object whose estimate leaves the image is
"out_of_view"; one without a detection while others are seen is "unmatched" (occluded, or
touching another one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_models.correction_model import CorrectionModel

STATUSES = ("detected", "corrected", "predicted", "unmatched", "out_of_view")


@dataclass(frozen=True)
class TrackerConfig:
    use_correction: bool = True
    associate: bool = True  # snap to a detection when one lies within gate_px
    gate_px: float = 10.0
    image_margin_px: float = 2.0  # an estimate this far outside the image is out of view


@dataclass
class TrackState:
    b: np.ndarray  # (N, 2) px
    status: list[str]
    warnings: list[str] = field(default_factory=list)
    # per object: px from its estimate to the nearest detection (NaN: no detections this frame);
    # measured on every frame with detections, whether or not the tracker snaps to them
    disagreement_px: np.ndarray | None = None


def disagreement_px(estimate: np.ndarray, detections_px: np.ndarray | None) -> np.ndarray | None:
    """Per object: distance (px) from its estimate to the nearest finite detection."""
    if detections_px is None:
        return None
    det = np.asarray(detections_px, dtype=np.float64).reshape(-1, 2)
    det = det[np.isfinite(det).all(1)]
    if not len(det):
        return np.full(len(estimate), np.nan)
    return np.linalg.norm(estimate[:, None] - det[None], axis=-1).min(1)


class ObjectTracker:
    def __init__(
        self, correction: CorrectionModel | None = None, config: TrackerConfig | None = None
    ) -> None:
        # its inference copy (BatchNorms folded): the model handed in may be trained further
        self.correction = None if correction is None else correction.for_inference()
        self.config = config or TrackerConfig()
        self.b: np.ndarray | None = None
        self._templates: torch.Tensor | None = None
        self.image_size: tuple[int, int] | None = None

    @property
    def initialised(self) -> bool:
        return self.b is not None

    def initialise(self, rgb: np.ndarray, centres_px: np.ndarray) -> TrackState:
        """Start tracking the objects at `centres_px` (N, 2) in `rgb`; all must be finite."""
        centres = np.asarray(centres_px, dtype=np.float64).reshape(-1, 2)
        if len(centres) == 0 or not np.isfinite(centres).all():
            raise ValueError(
                f"tracker needs every object's centre to start, got {centres.tolist()}"
            )
        self.b = centres.copy()
        self.image_size = (rgb.shape[1], rgb.shape[0])
        if self.correction is not None:
            with torch.no_grad():
                self._templates = self.correction.templates(
                    rgb_to_tensor(rgb), torch.from_numpy(centres).float()[None]
                )
        return TrackState(self.b.copy(), ["detected"] * len(self.b))

    def update(
        self,
        rgb: np.ndarray,
        predicted_px: np.ndarray | None = None,
        detections_px: np.ndarray | None = None,
    ) -> TrackState:
        """New estimate after a push. `predicted_px` (N, 2) from the forward model (rows may be
        NaN); `detections_px` (M, 2) from segmentation (NaN rows ignored).
        """
        if self.b is None:
            raise RuntimeError("tracker.update called before initialise")
        if (rgb.shape[1], rgb.shape[0]) != self.image_size:
            raise ValueError(
                f"image size {rgb.shape[1]}x{rgb.shape[0]} differs from the first "
                f"{self.image_size}"
            )
        n, warnings = len(self.b), []
        prior = self.b.copy()
        status = ["predicted"] * n
        if predicted_px is not None:
            pred = np.asarray(predicted_px, dtype=np.float64).reshape(-1, 2)
            if len(pred) != n:
                warnings.append(f"prediction has {len(pred)} objects, tracking {n}; ignored")
            else:
                ok = np.isfinite(pred).all(1)
                prior[ok] = pred[ok]
        w, h = self.image_size
        m = self.config.image_margin_px
        inside = (
            (prior[:, 0] > -m)
            & (prior[:, 0] < w - 1 + m)
            & (prior[:, 1] > -m)
            & (prior[:, 1] < h - 1 + m)
        )
        estimate = prior.copy()
        if self.config.use_correction and self.correction is not None and inside.any():
            with torch.no_grad():
                fixed = (
                    self.correction.correct(
                        self._templates,
                        rgb_to_tensor(rgb),
                        torch.from_numpy(prior).float()[None],
                        torch.from_numpy(inside)[None],
                    )[0]
                    .double()
                    .numpy()
                )
            if np.isfinite(fixed).all():
                estimate[inside] = fixed[inside]
                status = ["corrected" if i else s for i, s in zip(inside, status)]
            else:
                warnings.append("correction produced non-finite centres; kept the prior")
        if self.config.associate and detections_px is not None:
            det = np.asarray(detections_px, dtype=np.float64).reshape(-1, 2)
            det = det[np.isfinite(det).all(1)]
            if not len(
                det
            ):  # nothing seen at all (empty table, camera covered): every object unmatched
                status = ["unmatched" if i else s for i, s in zip(inside, status)]
            else:
                dist = np.linalg.norm(estimate[:, None] - det[None], axis=-1)
                taken: set[int] = set()
                for i in np.argsort(dist.min(1)):  # closest pairs first
                    j = next((int(j) for j in np.argsort(dist[i]) if j not in taken), None)
                    if j is not None and dist[i, j] <= self.config.gate_px:
                        estimate[i], status[i] = det[j], "detected"
                        taken.add(j)
                    elif inside[i]:
                        status[i] = "unmatched"
        estimate_inside = (
            (estimate[:, 0] > -m)
            & (estimate[:, 0] < w - 1 + m)
            & (estimate[:, 1] > -m)
            & (estimate[:, 1] < h - 1 + m)
        )
        for i in np.flatnonzero(~estimate_inside):
            status[i] = "out_of_view"
            estimate[i] = self.b[i]  # freeze at the last in-view estimate
            warnings.append(f"object {i} left the view; its last estimate is kept")
        for i in np.flatnonzero([s == "unmatched" for s in status]):
            warnings.append(
                f"object {i} has no detection within {self.config.gate_px:.0f} px (occluded or "
                "touching?)"
            )
        self.b = estimate
        gap = disagreement_px(estimate, detections_px)
        return TrackState(estimate.copy(), status, warnings, gap)
