"""The tracker core: prediction -> correction -> association, and its defined behaviour on odd
input.
"""

import numpy as np
import pytest

from ocmpc_perception.tracker import ObjectTracker, TrackerConfig

RGB = np.zeros((64, 64, 3), np.uint8)


def test_prediction_then_association_keeps_identities():
    t = ObjectTracker(None, TrackerConfig(gate_px=5.0))
    t.initialise(RGB, [[10.0, 10.0], [40.0, 40.0]])
    state = t.update(
        RGB, predicted_px=[[13.0, 10.0], [40.0, 37.0]], detections_px=[[40.0, 36.0], [14.0, 10.5]]
    )
    np.testing.assert_allclose(state.b, [[14.0, 10.5], [40.0, 36.0]])
    assert state.status == ["detected", "detected"]


def test_missing_detection_keeps_the_prediction_and_says_so():
    t = ObjectTracker(None)
    t.initialise(RGB, [[10.0, 10.0], [40.0, 40.0]])
    state = t.update(RGB, predicted_px=[[12.0, 10.0], [40.0, 42.0]], detections_px=[[12.5, 10.0]])
    np.testing.assert_allclose(state.b, [[12.5, 10.0], [40.0, 42.0]])
    assert (
        state.status == ["detected", "unmatched"]
        and "object 1 has no detection" in state.warnings[0]
    )


def test_object_leaving_the_view_is_frozen_with_a_warning():
    t = ObjectTracker(None)
    t.initialise(RGB, [[10.0, 10.0], [60.0, 40.0]])
    state = t.update(RGB, predicted_px=[[11.0, 10.0], [75.0, 40.0]], detections_px=[[11.0, 10.0]])
    assert state.status == ["detected", "out_of_view"]
    np.testing.assert_allclose(state.b[1], [60.0, 40.0])
    assert any("left the view" in w for w in state.warnings)


def test_bad_input_is_named():
    t = ObjectTracker(None)
    with pytest.raises(RuntimeError, match="before initialise"):
        t.update(RGB)
    with pytest.raises(ValueError, match="every object's centre"):
        t.initialise(RGB, [[np.nan, 1.0]])
    t.initialise(RGB, [[10.0, 10.0]])
    with pytest.raises(ValueError, match="image size"):
        t.update(np.zeros((32, 32, 3), np.uint8))
    state = t.update(RGB, predicted_px=[[1.0, 1.0], [2.0, 2.0]])
    assert "prediction has 2 objects, tracking 1" in state.warnings[0]
    state = t.update(RGB, predicted_px=[[np.nan, np.nan]], detections_px=np.zeros((0, 2)))
    np.testing.assert_allclose(
        state.b, [[10.0, 10.0]]
    )  # NaN prediction: the last estimate is used


def test_a_frame_without_any_detection_keeps_the_estimates_and_says_so():
    """Empty table / covered camera: every in-view object keeps its estimate, marked unmatched."""
    t = ObjectTracker(None, TrackerConfig())
    t.initialise(RGB, [[10.0, 10.0], [20.0, 12.0]])
    state = t.update(RGB, predicted_px=None, detections_px=np.full((2, 2), np.nan))
    np.testing.assert_allclose(state.b, [[10.0, 10.0], [20.0, 12.0]])
    assert state.status == ["unmatched", "unmatched"]
    assert all("has no detection" in w for w in state.warnings) and len(state.warnings) == 2
