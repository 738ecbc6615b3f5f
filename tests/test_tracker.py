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


# ---- the push window: no frames while the robot moves ------------------------------------------
def test_push_window_holds_frames_until_the_push_is_done_then_gives_the_prediction_once():
    from ocmpc_core.push_answer import Outcome, PushAnswer
    from ocmpc_perception.push_window import PushWindow

    w, pred = PushWindow(timeout_s=30.0), np.array([[0.6, 0.0, 0.035]])
    assert w.frame(1.0, 1.0) == (True, None)  # no push: every frame is used
    w.push_sent(2.0, pred, now_s=2.0)
    assert w.holding and w.frame(2.5, 2.5) == (False, None)  # the arm is in view
    w.answered(PushAnswer(Outcome.DONE, 2.0, 7.0), now_s=7.1)
    assert w.frame(6.9, 7.1) == (False, None)  # taken before the arm parked
    use, p = w.frame(7.0, 7.2)
    assert use and np.array_equal(p, pred)
    assert w.frame(7.1, 7.3) == (True, None)  # used once


def test_push_window_drops_the_prediction_of_a_push_not_executed_and_matches_stamps():
    from ocmpc_core.push_answer import Outcome, PushAnswer
    from ocmpc_perception.push_window import PushWindow

    w, pred = PushWindow(timeout_s=30.0), np.zeros((2, 3))
    w.push_sent(2.0, pred, now_s=2.0)
    w.answered(PushAnswer(Outcome.DONE, 1.0, 1.5), now_s=2.1)  # an older push's answer
    assert w.holding
    w.answered(PushAnswer(Outcome.NOT_EXECUTED, 2.0, None), now_s=3.0)  # unreachable: resume now
    assert w.frame(2.9, 3.1) == (False, None) and w.frame(3.0, 3.1) == (True, None)


def test_push_window_takes_an_answer_that_came_before_its_prediction_and_times_out():
    from ocmpc_core.push_answer import Outcome, PushAnswer
    from ocmpc_perception.push_window import PushWindow

    w, pred = PushWindow(timeout_s=5.0), np.ones((1, 3))
    w.answered(PushAnswer(Outcome.DONE, 4.0, 4.2), now_s=4.3)  # two topics, no order
    w.push_sent(4.0, pred, now_s=4.4)
    assert not w.holding and w.frame(4.2, 4.5)[1] is not None
    w.push_sent(10.0, pred, now_s=10.0)  # never answered
    assert w.frame(12.0, 14.0) == (False, None)
    use, p = w.frame(15.5, 15.5)  # past the timeout: on, with the prediction (as the planner)
    assert use and p is not None
    with pytest.raises(ValueError, match="timeout_s"):
        PushWindow(timeout_s=0)
