"""The closed-loop state every location-based controller keeps: a tracker's estimate and the latest
image.
"""

from __future__ import annotations

import numpy as np

from ocmpc_perception.tracker import ObjectTracker, TrackState


class TrackedState:
    """Mixin: `self.tracker` (an ObjectTracker) and `self.image`, updated after every push."""

    tracker: ObjectTracker
    image: np.ndarray | None

    def observe(
        self,
        rgb: np.ndarray,
        predicted_px: np.ndarray | None,
        detections_px: np.ndarray | None = None,
    ) -> TrackState:
        """The image after the executed push: the state is the corrected prediction."""
        state = self.tracker.update(rgb, predicted_px, detections_px)
        self.image = rgb
        return state

    def set_observation(self, rgb: np.ndarray, centres_px: np.ndarray) -> None:
        """Use an external estimate (the tracker node, or true centres for an oracle) instead of
        the tracker's.
        """
        centres_px = np.asarray(centres_px, dtype=np.float64).reshape(-1, 2)
        if self.tracker.b is not None and centres_px.shape != self.tracker.b.shape:
            raise ValueError(
                f"observation has {len(centres_px)} object(s), the plan {len(self.tracker.b)}"
            )
        self.tracker.b, self.image = centres_px.copy(), rgb

    def pixels_to_metres(self, pixels: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def estimated_xy_m(self) -> np.ndarray | None:
        """The estimate on the table (metres, `base`): what detections are checked against."""
        return None if self.tracker.b is None else self.pixels_to_metres(self.tracker.b)
