"""Objects the robot must not touch (issue 27): the one stroke check, the planners that sample
around it, the benchmark's `indirect` scenario and the world's refusal."""

from dataclasses import replace

import numpy as np
import pytest

from ocmpc_core.keep_out import KeepOut, shorten_strokes, stroke_clearance
from ocmpc_core.push_envelope import PushRejected
from ocmpc_evaluation import benchmark
from ocmpc_evaluation.episode_log import record_from_json
from ocmpc_evaluation.episode_metrics import EpisodeRecord, summarise
from ocmpc_evaluation.scenarios import make_scenario


def test_stroke_clearance_is_the_distance_to_the_segment():
    starts, ends = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    centres = np.array([[0.5, 0.3], [-0.4, 0.3], [1.3, -0.4], [0.2, 0.0]])
    np.testing.assert_allclose(stroke_clearance(starts, ends, centres)[0], [0.3, 0.5, 0.5, 0.0])
    # a zero-length stroke: the distance to its point
    assert stroke_clearance(np.zeros(2), np.zeros(2), np.array([[3.0, 4.0]]))[0] == 5.0


def test_a_stroke_into_a_keep_out_radius_ends_where_it_would_enter_it():
    centres, r = np.array([[0.0, 0.0], [0.3, 0.0]]), 0.1
    starts = np.array([[-0.3, 0.0], [-0.3, 0.2], [0.05, 0.0], [0.15, 0.0], [-0.3, 0.05]])
    ends = np.array([[0.5, 0.0], [0.5, 0.2], [0.0, 0.0], [0.16, 0.0], [-0.25, 0.05]])
    cut = shorten_strokes(starts, ends, centres, r)
    np.testing.assert_allclose(cut[0], [-0.1, 0.0], atol=1e-6)  # through both: the first met
    np.testing.assert_allclose(cut[1], ends[1])  # passes 0.2 m away: as it was
    np.testing.assert_allclose(cut[2], ends[2])  # starts inside: left for the check to refuse
    np.testing.assert_allclose(cut[3], ends[3])  # starts inside the second's radius: left too
    np.testing.assert_allclose(cut[4], ends[4])  # ends before it reaches the radius
    assert stroke_clearance(starts[0], cut[0], centres).min() >= r
    # at random: every cut stroke that starts clear keeps clear, along its own direction
    rng = np.random.default_rng(0)
    s = rng.uniform(-0.4, 0.4, (2000, 2))
    e = s + rng.uniform(-0.1, 0.1, (2000, 2))
    cut = shorten_strokes(s, e, centres, r)
    clear_start = (np.linalg.norm(s[:, None] - centres, axis=2) >= r).all(1)
    assert (stroke_clearance(s, cut, centres).min(1)[clear_start] >= r).all()
    assert ((cut - s) * (e - s)).sum(1).min() >= 0
    assert (np.linalg.norm(cut - s, axis=1) <= np.linalg.norm(e - s, axis=1) + 1e-12).all()
    assert (~np.isclose(cut, e).all(1)).sum() > 50  # many were cut


def test_keep_out_check_names_the_object_and_the_clearance():
    zone = KeepOut(np.array([[0.6, 0.0], [0.7, 0.1]]), 0.05, ("B", "C"))
    zone.check([0.5, -0.1], [0.55, -0.1])  # 0.11 m from B: fine
    with pytest.raises(PushRejected, match=r"passes 0\.020 m from keep-out C at \(0\.700, 0\.100\)"
                                           r" m; it must keep 0\.050 m"):
        zone.check([0.65, 0.12], [0.75, 0.12])
    clear = zone.clear(np.array([[0.5, -0.1], [0.65, 0.12]]),
                       np.array([[0.55, -0.1], [0.75, 0.12]]))
    assert clear.tolist() == [True, False]
    with pytest.raises(ValueError, match="finite"):
        KeepOut(np.array([[np.nan, 0.0]]), 0.05)


def _indirect_mpc(cell, seed: int, **overrides):
    """The benchmark's ocmpc controller for an `indirect` episode (MPCConfig `overrides`)."""
    config = replace(benchmark.BenchmarkConfig(), compile=False)
    bank = benchmark.ModelBank(config)
    scenario = make_scenario(cell, "indirect", seed, config.distance_m)
    sensor = benchmark.CellSensor(cell, benchmark.sim_camera(config), seed)
    mpc = benchmark.build_controller("ocmpc", cell, config, seed, bank, sensor, scenario)
    if overrides:
        mpc = type(mpc)(bank.get("forward_in"), mpc.camera, mpc.envelope, None,
                        replace(mpc.config, **overrides), seed=3)
    return scenario, sensor, mpc


def _start(cell, scenario, sensor, mpc, goal_shift_px=(0.0, 0.0)) -> None:
    """Start `mpc` on the scenario's first frame, with the true centres (A's goal shifted)."""
    heights = np.array([o.height for o in cell.objects])
    cam = sensor.camera
    goal_px = cam.project(np.column_stack([scenario.goal[:, :2], heights]))
    goal_px[0] += goal_shift_px
    rgb = sensor.see(cell.render(depth=False, segmentation=False).rgb)
    mpc.start(rgb, cam.project(np.column_stack([scenario.start[:, :2], heights])),
              sensor.see(cell.goal_image(scenario.goal)), goal_px)


@pytest.mark.parametrize("seed", [1000, 1001])
def test_the_planner_samples_and_sends_only_pushes_that_keep_clear(cell, seed):
    scenario, sensor, mpc = _indirect_mpc(cell, seed)
    assert mpc.config.keep_out == (1,) and mpc.config.goal_objects == (1,)
    radius = mpc.config.keep_out_radius_m
    assert radius == pytest.approx(cell.objects[1].bounding_radius + 0.015)
    # the search keeps a margin beyond the executors' radius (the estimate may be a few mm off)
    planned = radius + mpc.config.keep_out_margin_m
    assert mpc.config.keep_out_margin_m > 0
    _start(cell, scenario, sensor, mpc)
    push, _, record = mpc.plan()
    b_now = mpc.pixels_to_metres(mpc.tracker.b)[1]
    assert stroke_clearance(push[0], push[1], b_now[None])[0] >= planned
    for it in record.history:  # every sequence the search kept has a first push clear of B
        finite = np.isfinite(it["costs"])
        assert finite.any()
        first = it["samples"][finite, 0]
        assert (stroke_clearance(first[:, 0], first[:, 1], b_now[None])[:, 0] >= planned).all()
    # every sampled push that starts clear of B's estimate was cut at the planning radius (a
    # push aimed at B, e.g. driving A into it, goes as far as it may), not thrown away
    pushes = np.concatenate([it["samples"] for it in record.history]).reshape(-1, 2, 2)
    starts_clear = np.linalg.norm(pushes[:, 0] - b_now, axis=1) >= planned
    gap = stroke_clearance(pushes[:, 0], pushes[:, 1], b_now[None])[:, 0]
    assert (gap[starts_clear] >= planned - 1e-6).all()
    # the search's starts were drawn around A only: the first iteration's starts are near A
    starts = record.history[0]["samples"][:, 0, 0]
    a, b = scenario.start[0, :2], scenario.start[1, :2]
    near_a = np.linalg.norm(starts - a, axis=1) < np.linalg.norm(starts - b, axis=1)
    assert near_a.mean() > 0.6


def test_fast_and_reference_rollouts_plan_the_same_push_with_keep_out_and_tools(cell):
    pushes = {}
    for rollout in ("fast", "eager"):
        scenario, sensor, mpc = _indirect_mpc(cell, 1002, rollout=rollout)
        _start(cell, scenario, sensor, mpc)
        pushes[rollout] = mpc.plan()[0]
    np.testing.assert_allclose(pushes["fast"], pushes["eager"], atol=1e-4)


def test_a_tool_objects_goal_does_not_count_in_the_cost(cell):
    """With A a tool (goal_objects=(1,)), moving A's goal changes no sample's cost."""
    costs = []
    for shift in (0.0, 30.0):
        scenario, sensor, mpc = _indirect_mpc(cell, 1003)
        _start(cell, scenario, sensor, mpc, goal_shift_px=(shift, 0.0))
        costs.append(mpc.plan()[2].history[0]["costs"])
    np.testing.assert_allclose(costs[0], costs[1], rtol=1e-5)


def test_greedy_never_pushes_a_keep_out_object_and_says_when_no_push_keeps_clear(cell):
    from ocmpc_planner.baselines.greedy_push import GreedyPushConfig, GreedyPushPlanner

    config = benchmark.BenchmarkConfig()
    scenario = make_scenario(cell, "two_objects", 5, config.distance_m)
    sensor = benchmark.CellSensor(cell, benchmark.sim_camera(config), 5)
    cam, heights = sensor.camera, np.array([o.height for o in cell.objects])
    rgb = sensor.see(cell.render(depth=False, segmentation=False).rgb)
    start_px = cam.project(np.column_stack([scenario.start[:, :2], heights]))
    goal_px = cam.project(np.column_stack([scenario.goal[:, :2], heights]))
    for radius, far in ((0.01, True), (2.0, False)):
        greedy = GreedyPushPlanner(cam, cell.config.envelope, None,
                                   GreedyPushConfig(keep_out=(0,), keep_out_radius_m=radius))
        greedy.start(rgb, start_px, rgb, goal_px)
        if far:
            push = greedy.plan()[0]
            # it pushes object 1 (toward its goal), never object 0
            to_goal = scenario.goal[1, :2] - scenario.start[1, :2]
            assert np.dot(push[1] - push[0], to_goal) > 0
            assert stroke_clearance(push[0], push[1], scenario.start[None, 0, :2])[0] >= radius
        else:
            with pytest.raises(RuntimeError, match="no greedy push keeps clear"):
                greedy.plan()


def test_the_world_refuses_a_push_into_a_keep_out_object(cell):
    """The benchmark's executor check: a controller that pushes B straight gets every such push
    refused, B does not move, and the controller observes the next frame without the push's
    prediction (nothing moved: as the tracker node drops it on a `rejected` answer)."""
    scenario = make_scenario(cell, "indirect", 1004, 0.225)
    observed = []

    class PushesB:
        def start(self, *a):
            pass

        def plan(self):
            b = cell.poses()[1, :2]
            return np.stack([b - [0.06, 0.0], b + [0.0, 0.0]]), np.ones((2, 2)), None

        def observe(self, rgb, predicted_px, *a):
            observed.append(predicted_px)

        def estimated_distances_m(self):
            return np.array([0.0, 1.0])

        def pixels_to_metres(self, px):
            return px

    before = cell.poses()[1, :2].copy()
    record, _ = benchmark.run_episode(cell, scenario, "analytic", PushesB(), steps=3,
                                      stop_m=0.01)
    assert record.refused_pushes == 3
    assert observed == [None] * 3
    np.testing.assert_allclose(cell.poses()[1, :2], before, atol=1e-6)
    assert record.max_displacement_m[1] < 1e-6


def test_records_score_only_the_goal_objects_and_keep_the_displacements():
    # object 0 a tool far from its goal, object 1 scored within 1 cm
    r = EpisodeRecord("indirect", "ocmpc", 7, np.array([[0.0, 0.12], [0.3, 0.008]]),
                      [5.0], max_displacement_m=[0.31, 0.12], goal_objects=(1,))
    assert r.succeeded(0.02) and r.curve(1).tolist() == [0.12, 0.008]
    again = record_from_json(r.to_json())
    assert again.outcome() == r.outcome() and again.goal_objects == (1,)
    row = summarise([r, again], 1, 7)
    assert row["success_rate_2cm"] == 1.0 and row["max_displacement_median_m"] == [0.31, 0.12]
    assert row["mean_initial_distance_m"] == pytest.approx(0.12)


def test_keep_out_or_goal_objects_beyond_the_goal_end_the_episode_before_it_starts(cell):
    from ocmpc_planner.episode import EpisodeConfig, PushEpisode

    for overrides, config, why in (
            ({"keep_out": (5,)}, EpisodeConfig(), "keep_out names object 5"),
            ({}, EpisodeConfig(goal_objects=(3,)), "goal_objects (3,)")):
        scenario, sensor, mpc = _indirect_mpc(cell, 1005, **overrides)
        episode = PushEpisode(mpc, config)
        heights = np.array([o.height for o in cell.objects])
        px = sensor.camera.project(np.column_stack([scenario.start[:, :2], heights]))
        rgb = sensor.see(cell.render(depth=False, segmentation=False).rgb)
        report = episode.start(rgb, px, rgb, px)
        assert report.state == "failed" and why in report.message, report.message
        assert "not starting" in report.message


def test_the_simulator_as_a_model_predicts_the_cells_own_push():
    """sim_model_probe's ceiling plans with the cell's physics: one push rolled out from the
    world's state lands where the cell's own push puts the objects; a push that misses every
    object is not simulated, and a sequence passing over the keep-out object scores infinity."""
    from ocmpc_evaluation.sim_model_probe import SimulatedPushes
    from ocmpc_sim_bridge.push_cell import PushCell

    cell = PushCell()
    scenario = make_scenario(cell, "indirect", 500, 0.225)
    sim = SimulatedPushes(cell, threads=2)
    before, state = cell.poses(), sim.state()
    np.testing.assert_allclose(sim.poses(state[None])[0], before, atol=1e-9)
    towards_b = (before[1, :2] - before[0, :2]) / np.linalg.norm(before[1, :2] - before[0, :2])
    start = before[0, :2] - towards_b * (scenario.radii[0] + 0.015)
    starts = np.stack([start, before[0, :2] + 0.15 * towards_b[::-1]])  # A's push; a far miss
    ends = starts + 0.05 * towards_b
    predicted = sim.poses(sim.push(np.stack([state, state]), starts, ends))
    assert sim.pushes_simulated == 1  # the miss moves nothing and costs no simulation
    np.testing.assert_array_equal(predicted[1], before)
    cell.push(starts[0], ends[0])
    after = cell.poses()
    assert np.linalg.norm(after[0, :2] - before[0, :2]) > 0.01  # A moved
    np.testing.assert_allclose(predicted[0, :, :2], after[:, :2], atol=1e-4)
    over_b = np.array([[[before[1, :2] - 0.02 * towards_b, before[1, :2] + 0.02 * towards_b]]])
    goal = scenario.goal[:, :2]
    costs = sim.costs(sim.state(), np.concatenate([over_b, over_b * 0 + ends[0]]), goal, [1], [1],
                      0.07)
    assert np.isinf(costs[0]) and np.isfinite(costs[1])
    np.testing.assert_allclose(costs[1], np.sum((after[1, :2] - goal[1]) ** 2), rtol=1e-6)


def test_behind_cost_is_zero_where_the_tool_would_push_the_goal_object_to_its_goal():
    import torch

    from ocmpc_planner.fast_rollout import behind_cost

    goal_b = torch.tensor([[[0.0, 0.0], [100.0, 50.0]]])  # A's goal (unused), B's goal
    radius = torch.tensor([[6.0, 4.0]])
    goal_w, tool_w = torch.tensor([[0.0, 1.0]]), torch.tensor([[1.0, 0.0]])
    b_at = torch.tensor([[[40.0, 50.0], [50.0, 50.0]]])  # A touching B, on its far side
    b_off = torch.tensor([[[50.0, 40.0], [50.0, 50.0]]])  # A beside B
    costs = behind_cost(torch.cat([b_at, b_off]), goal_b, goal_w, tool_w, radius)
    assert costs[0] == pytest.approx(0.0, abs=1e-9)
    assert costs[1] == pytest.approx(10.0 ** 2 + 10.0 ** 2)
    # no tools, no term
    assert behind_cost(b_off, goal_b, goal_w, torch.zeros(1, 2), radius).item() == 0.0


def test_object_radii_are_each_blobs_extent_and_touching_objects_share_theirs():
    from ocmpc_planner.table_plane import object_radii_px

    v, u = np.mgrid[:100, :100]
    centres = np.array([[30.0, 40.0], [50.0, 40.0], [90.0, 90.0]])
    apart = (np.hypot(u - 30, v - 40) <= 10) | (np.hypot(u - 50, v - 40) <= 5)
    np.testing.assert_allclose(object_radii_px(apart, centres), [10.0, 5.0, 0.0], atol=0.5)
    touching = (np.hypot(u - 30, v - 40) <= 10) | (np.hypot(u - 45, v - 40) <= 5)
    radii = object_radii_px(touching, np.array([[30.0, 40.0], [45.0, 40.0]]))
    # split by nearness: the larger exact, the smaller overstated (the MPC takes the smaller of
    # the scene's and the goal image's)
    assert radii[0] == pytest.approx(10.0, abs=0.5) and 5.0 <= radii[1] <= 10.0


def test_object_extents_take_the_smaller_view_and_a_missed_object_the_largest(caplog):
    import logging

    from ocmpc_planner.table_plane import object_extents_px

    v, u = np.mgrid[:100, :100]
    disc = lambda x, y, r: np.hypot(u - x, v - y) <= r  # noqa: E731
    scene_px = np.array([[30.0, 40.0], [45.0, 40.0], [80.0, 80.0]])  # 0 and 1 touch; 2 unseen
    goal_px = np.array([[30.0, 70.0], [60.0, 20.0], [10.0, 90.0]])  # apart; 2 unseen again
    scene = disc(30, 40, 10) | disc(45, 40, 5)
    goal = disc(30, 70, 10) | disc(60, 20, 5)
    with caplog.at_level(logging.WARNING):
        extents = object_extents_px(scene, scene_px, goal, goal_px)
        seen = object_extents_px(scene, scene_px[:2], goal, goal_px[:2])
    np.testing.assert_allclose(extents, [10.0, 5.0, 10.0], atol=0.5)
    np.testing.assert_allclose(seen, [10.0, 5.0], atol=0.5)
    # the guess is said, once, naming the object; two objects seen say nothing
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "[2]" in warnings[0] and "largest found" in warnings[0], warnings


def test_the_tool_weight_draws_the_tool_towards_its_pushing_pose(cell):
    """indirect: with the tool term, the first plan is predicted to bring A closer to the pose
    behind B from which it would push B to B's goal; without it the cost is flat until a
    shove is predicted, so the plan has no reason to."""
    import torch

    from ocmpc_perception.segmentation import object_mask
    from ocmpc_planner.fast_rollout import behind_cost
    from ocmpc_planner.table_plane import object_radii_px

    predicted = {}
    for weight in (0.0, 0.3):
        scenario, sensor, mpc = _indirect_mpc(cell, 1004, tool_weight=weight)
        assert mpc.config.tool_weight == weight
        _start(cell, scenario, sensor, mpc)
        _, predicted[weight], _ = mpc.plan()
    radius = torch.from_numpy(object_radii_px(object_mask(mpc.image, mpc.config.segmentation),
                                              mpc.tracker.b)).float()[None]
    assert (radius > 3).all()  # px: both objects found in the image
    w = torch.tensor([[0.0, 1.0]])

    def behind(b: np.ndarray) -> float:
        b = torch.as_tensor(b, dtype=torch.float32)[None]
        return behind_cost(b, mpc.goal.b, w, 1 - w, radius).item()

    assert behind(predicted[0.3]) < behind(mpc.tracker.b)
    assert behind(predicted[0.3]) < behind(predicted[0.0])
