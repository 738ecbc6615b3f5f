"""graph_demos: what each --sizes entry asks of the bridge, and the line each run leaves."""

import pytest

from ocmpc_evaluation.graph_demos import camera_setting, describe


def test_sizes_are_presets_or_width_by_height_of_the_qhd_camera():
    assert camera_setting("kinect2_hd") == {"camera": "kinect2_hd"}
    assert camera_setting("640x480") == {
        "camera": "kinect2_qhd",
        "image_width": 640,
        "image_height": 480,
    }
    with pytest.raises(SystemExit, match="neither a preset"):
        camera_setting("huge")


def test_a_run_line_says_the_ground_truth_verdict_and_the_timings():
    summary = {
        "success": False,
        "final_distance_per_object_m": [0.0123, 0.0456],
        "steps": 40,
        "planner_state": "failed",
        "image_to_push_ms": [90.0, 100.0, 110.0],
        "plan_ms": [40.0, 50.0, float("nan")],
        "pushes_executed": 9,
        "pushes_not_executed": 30,
        "pushes_rejected": 1,
        "pushes_unanswered": 0,
    }
    line = describe("kinect2_qhd", 0, summary)
    assert "miss" in line and "[0.012, 0.046]" in line and "40 pushes" in line
    assert "median 100.0 ms" in line and "planner: failed)" in line
    # what the executor did with the pushes; a count of none is left out
    assert "(9 executed, 30 not executed, 1 rejected;" in line and "unanswered" not in line
    assert "planning median 45.0" in line  # a step without a plan time is left out
    assert "SUCCESS" in describe("kinect2_qhd", 1, {**summary, "success": True})
