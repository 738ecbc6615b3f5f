"""Classical segmentation on real sim renders: every object found, centres close; goal matching."""

import numpy as np
import pytest

from ocmpc_perception.goal_match import match_goal
from ocmpc_perception.segmentation import SegmentationConfig, detect_objects
from ocmpc_sim_bridge.cell_scene import SHAPES


@pytest.mark.parametrize("method", ["saturation", "depth", "reference"])
def test_every_object_found_with_centres_within_two_pixels(cell, method):
    px_errors, cm_errors = [], []
    for seed in range(12):
        n = 1 + seed % 4
        states = cell.reset(seed=seed, n_objects=n, shapes=SHAPES)
        frame = cell.render()
        reference = cell.background_image() if method == "reference" else None
        dets = detect_objects(
            frame.rgb, SegmentationConfig(method=method), frame.depth, cell.camera, reference
        )
        assert len(dets) == n, f"seed {seed}: found {len(dets)} of {n} objects"
        for s in states:
            d = min(dets, key=lambda d: np.linalg.norm(d.pixel - s.pixel))
            px_errors.append(np.linalg.norm(d.pixel - s.pixel))
            cm_errors.append(100 * np.linalg.norm(d.point[:2] - s.xy))
    print(
        f"{method}: centre error mean {np.mean(px_errors):.2f} px / {np.mean(cm_errors):.2f} cm, "
        f"max {np.max(px_errors):.2f} px / {np.max(cm_errors):.2f} cm"
    )
    assert np.max(px_errors) < 2.0 and np.mean(px_errors) < 1.0
    assert np.max(cm_errors) < 1.0


def test_touching_objects_of_different_colours_are_split(cell):
    cell.reset(
        seed=4, n_objects=2, shapes=("bar",), poses=np.array([[0.62, 0.0, 0.0], [0.68, 0.0, 0.0]])
    )
    cell.set_poses(
        np.array(
            [
                [0.62, 0.0, np.pi / 2],
                [
                    0.62 + cell.objects[0].boxes[0][3] + cell.objects[1].boxes[0][3] + 0.001,
                    0.0,
                    np.pi / 2,
                ],
            ]
        )
    )
    frame = cell.render()
    merged = detect_objects(frame.rgb, SegmentationConfig(split_hues=False))
    split = detect_objects(frame.rgb, SegmentationConfig())
    assert len(merged) == 1 and len(split) == 2
    for s in cell.object_states():
        assert min(np.linalg.norm(d.pixel - s.pixel) for d in split) < 2.0


def test_empty_table_and_missing_inputs(cell):
    cell.reset(seed=0, n_objects=1)
    assert detect_objects(cell.background_image(), SegmentationConfig()) == []
    rgb = cell.render().rgb
    with pytest.raises(ValueError, match="needs an empty-table image"):
        detect_objects(rgb, SegmentationConfig(method="reference"))
    with pytest.raises(ValueError, match="needs a depth image"):
        detect_objects(rgb, SegmentationConfig(method="depth"))
    with pytest.raises(ValueError, match="method must be one of"):
        SegmentationConfig(method="magic")


def test_goal_objects_are_matched_when_permuted(cell):
    rng = np.random.default_rng(0)
    for seed in range(6):
        n = 2 + seed % 3
        cell.reset(seed=seed, n_objects=n)
        current = detect_objects(cell.render().rgb, SegmentationConfig())
        poses = cell.poses()
        goal_poses = poses.copy()
        goal_poses[:, :2] = poses[
            rng.permutation(n), :2
        ]  # every object goes where another one was
        goal_poses[:, 2] = rng.uniform(-np.pi, np.pi, n)
        goal = detect_objects(cell.goal_image(goal_poses), SegmentationConfig())
        match = match_goal(current, goal).goal_of
        for i, det in enumerate(current):
            k = int(np.argmin([np.linalg.norm(det.pixel - s.pixel) for s in cell.object_states()]))
            cell_goal_px = cell.camera.project(
                [[*goal_poses[k, :2], cell.config.table_z + cell.objects[k].height]]
            )[0]
            assert np.linalg.norm(goal[match[i]].pixel - cell_goal_px) < 2.0, (
                f"seed {seed}: object {k} mismatched"
            )
    missing = match_goal(current, goal[:1])
    assert not missing.usable and sum(g is None for g in missing.goal_of) == len(current) - 1


@pytest.mark.parametrize("tip_z", [0.15, 0.006])
def test_the_arm_in_view_is_never_detected_as_an_object(tip_z):
    """The Sawyer's red links are as saturated as the objects: with depth, what reaches higher
    than height_max_m (the hand above the finger) is the robot; off, the arm shows up."""
    from ocmpc_sawyer.finger_ik import FingerIK
    from ocmpc_sim_bridge.camera_presets import cell_config
    from ocmpc_sim_bridge.push_cell import CellConfig, PushCell

    cell = PushCell(cell_config("kinect2_sd", base=CellConfig(robot="sawyer")))
    try:
        cell.reset(0, 2, ("cylinder",), poses=np.array([[0.8, -0.12, 0.0], [0.8, 0.12, 0.0]]))
        target = FingerIK().solve(np.array([0.65, 0.05, tip_z]), seed=cell.arm.park_q)
        assert target.reached
        cell.arm.place(target.q)
        frame = cell.render(segmentation=False)
        config = SegmentationConfig(method="saturation")
        found = detect_objects(frame.rgb, config, frame.depth, cell.camera)
        truth = cell.camera.project([[*s.xy, s.z] for s in cell.object_states()])
        assert len(found) == 2, [d.pixel for d in found]
        near = np.linalg.norm(np.array([d.pixel for d in found])[:, None] - truth[None], axis=-1)
        assert near.min(axis=0).max() < 4.0  # both objects, where they are
        blind = SegmentationConfig(method="saturation", height_max_m=0.0)
        assert len(detect_objects(frame.rgb, blind, frame.depth, cell.camera)) > 2
    finally:
        cell.close()
