"""The MuJoCo pushing cell core (no rclpy): physics of a push, camera geometry, envelope, seeds."""

import numpy as np
import pytest

from ocmpc_core.push_envelope import PushRejected
from ocmpc_sim_bridge.cell_scene import SHAPES


def test_push_moves_the_contacted_object_along_the_push_and_leaves_a_far_one(cell):
    cell.reset(seed=3, n_objects=2, poses=np.array([[0.60, -0.10, 0.0], [0.78, 0.14, 1.0]]))
    before = cell.object_states()
    direction = np.array([1.0, 0.0])
    start = before[0].xy - 0.07 * direction
    outcome = cell.push(start, start + 0.05 * direction)
    after = cell.object_states()
    assert outcome.executed, outcome.reason
    moved = after[0].xy - before[0].xy
    assert moved @ direction > 0.005, f"pushed object moved only {moved} m"
    assert abs(moved @ np.array([0.0, 1.0])) < 0.5 * (moved @ direction)
    assert np.linalg.norm(after[1].xy - before[1].xy) < 1e-4


@pytest.mark.parametrize("seed", range(8))
def test_true_centres_project_inside_their_masks(cell, seed):
    n = 1 + seed % 4
    states = cell.reset(seed=seed, n_objects=n, shapes=SHAPES)
    seg = cell.render(depth=False, segmentation=True).segmentation
    assert sorted(np.unique(seg).tolist()) == list(range(n + 1))
    for k, s in enumerate(states):
        u, v = np.rint(s.pixel).astype(int)
        assert seg[v, u] == k + 1, (
            f"object {k} ({cell.objects[k].shape}) centre pixel {s.pixel} not on its mask"
        )


def test_depth_at_each_centre_is_the_object_height_and_back_projects_to_it(cell):
    states = cell.reset(seed=11, n_objects=4, shapes=SHAPES)
    frame = cell.render()
    cam = cell.camera
    table_depth = cam.position[2] - cell.config.table_z
    for k, s in enumerate(states):
        d = cam.sample_depth(frame.depth, s.pixel)[0]
        assert d == pytest.approx(table_depth - cell.objects[k].height, abs=1.5e-3)
        p = cam.pixel_depth_to_base(np.rint(s.pixel), [d])[0]
        np.testing.assert_allclose(p[:2], s.xy, atol=0.004)  # within a pixel's footprint
    corner = cam.sample_depth(frame.depth, [[1, 1]])[0]
    ray = cam.pixel_to_plane([[1, 1]], cell.config.table_z)[0]
    assert corner == pytest.approx(
        cam.position[2] - ray[2], abs=1e-3
    )  # REP 118: along the optical axis


def test_rendered_centre_matches_the_camera_model_to_a_fraction_of_a_pixel(cell):
    """A cylinder under the camera: mask centroid == projection of its centre (principal point,
    axes).
    """
    cell.reset(
        seed=0,
        n_objects=1,
        shapes=("cylinder",),
        poses=np.array([[*cell.config.table_centre, 0.0]]),
    )
    offsets = [(0.0, 0.0), (0.05, 0.0), (0.0, -0.05)]
    for dx, dy in offsets:
        x, y = np.add(cell.config.table_centre, (dx, dy))
        cell.set_poses(np.array([[x, y, 0.0]]))
        seg = cell.render(depth=False, segmentation=True).segmentation
        vs, us = np.nonzero(seg == 1)
        expected = cell.object_states()[0].pixel
        assert np.hypot(us.mean() - expected[0], vs.mean() - expected[1]) < 0.6, (dx, dy)


def test_envelope_rejections_move_nothing(cell):
    cell.reset(seed=5, n_objects=2)
    qpos = cell.data.qpos.copy()
    env = cell.config.envelope
    for start, end, reason in [
        ((env.x_min - 0.05, 0.0), (env.x_min, 0.0), "outside"),
        ((0.6, 0.0), (0.6 + env.max_length_m + 0.01, 0.0), "exceeds"),
        ((np.nan, 0.0), (0.6, 0.0), "not finite"),
    ]:
        with pytest.raises(PushRejected, match=reason):
            cell.push(start, end)
    np.testing.assert_array_equal(cell.data.qpos, qpos)


def test_start_on_an_object_is_not_lowered(cell):
    states = cell.reset(seed=6, n_objects=1)
    qpos = cell.data.qpos.copy()
    outcome = cell.push(states[0].xy, states[0].xy + [0.03, 0.0])
    assert not outcome.executed and "lies on object 0" in outcome.reason
    np.testing.assert_allclose(cell.data.qpos, qpos, atol=1e-9)


def _episode(cell, seed):
    states = cell.reset(seed=seed, n_objects=2)
    frames = [cell.render().rgb]
    for k, s in enumerate(states):
        start = s.xy - [0.065, 0.0]
        cell.push(start, start + [0.05, 0.0])
        frames.append(cell.render().rgb)
    return np.stack(frames), cell.poses()


def test_seeds_are_deterministic(cell):
    frames_a, poses_a = _episode(cell, 21)
    frames_b, poses_b = _episode(cell, 21)
    np.testing.assert_array_equal(frames_a, frames_b)
    np.testing.assert_array_equal(poses_a, poses_b)
    frames_c, _ = _episode(cell, 22)
    assert np.abs(frames_a[0].astype(int) - frames_c[0]).mean() > 1.0


def test_goal_image_renders_a_configuration_and_leaves_the_scene(cell):
    cell.reset(seed=8, n_objects=2)
    poses = cell.poses()
    current = cell.render().rgb
    goal_poses = poses + [[0.05, 0.03, 0.5], [-0.04, -0.02, -0.3]]
    goal = cell.goal_image(goal_poses)
    np.testing.assert_array_equal(cell.poses(), poses)
    np.testing.assert_array_equal(cell.render().rgb, current)
    assert np.abs(goal.astype(int) - current).sum() > 0
    cell.set_poses(goal_poses)
    np.testing.assert_array_equal(cell.render().rgb, goal)


def test_objects_have_distinct_colours_and_sizes_in_range(cell):
    for seed in range(5):
        cell.reset(seed=seed, n_objects=4, shapes=SHAPES)
        colours = {o.rgb for o in cell.objects}
        assert len(colours) == 4
        r = cell.config.ranges
        for o in cell.objects:
            assert r.height[0] <= o.height <= r.height[1]
            assert (
                r.mass[0] <= o.mass <= r.mass[1] and r.friction[0] <= o.friction <= r.friction[1]
            )


def test_bad_reset_arguments_are_named(cell):
    with pytest.raises(ValueError, match="unknown shapes"):
        cell.reset(seed=0, n_objects=2, shapes=("sphere",))
    with pytest.raises(ValueError, match="n_objects"):
        cell.reset(seed=0, n_objects=0)
