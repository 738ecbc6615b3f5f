"""The closed-loop benchmark (issue 6): scenarios, metrics on a hand-made trajectory, every
method's episode.
"""

import json
from dataclasses import replace

import numpy as np
import pytest

from ocmpc_evaluation import benchmark
from ocmpc_evaluation.episode_metrics import EpisodeRecord, summarise
from ocmpc_evaluation.scenarios import (
    INDIRECT_DISTANCE_M,
    OBJECTS,
    SCENARIOS,
    blocks_path,
    make_scenario,
)
from ocmpc_sim_bridge.push_cell import circles_apart

CONFIG = benchmark.BenchmarkConfig()


@pytest.mark.parametrize("kind", SCENARIOS)
def test_scenarios_keep_the_distance_and_the_workspace(cell, kind):
    env, margin = cell.config.envelope, cell.config.object_margin_m
    for seed in range(4):
        s = make_scenario(cell, kind, seed, CONFIG.distance_m)
        assert s.n_objects == OBJECTS.get(kind, 2)
        # the start is where the cell settled the objects: within 3 mm of the placed layout
        # (the blocker of `around` stays: its goal is its start)
        want = np.full(s.n_objects, CONFIG.distance_m)
        if kind == "around":
            want[1] = 0.0
        if kind == "indirect":  # A (a tool) starts at its goal, B's goal is 10-15 cm away
            lo, hi = INDIRECT_DISTANCE_M
            assert s.distances_m()[0] < 0.003 and lo - 0.003 < s.distances_m()[1] < hi + 0.003
            assert s.keep_out == (1,) and s.goal_objects == (1,)
            away = s.goal[1, :2] - s.start[1, :2]  # A is behind B, against B's way to its goal
            assert np.dot(s.start[0, :2] - s.start[1, :2], away) < 0
        else:
            assert np.allclose(s.distances_m(), want, atol=0.003), s.distances_m()
        assert circles_apart(s.start[:, :2], s.radii) and circles_apart(s.goal[:, :2], s.radii)
        np.testing.assert_allclose(cell.poses()[:, :2], s.start[:, :2], atol=1e-9)
        for poses in (s.start, s.goal):
            for (x, y, _), r in zip(poses, s.radii):
                assert env.x_min + margin + r - 0.003 <= x <= env.x_max - margin - r + 0.003
                assert env.y_min + margin + r - 0.003 <= y <= env.y_max - margin - r + 0.003
        if kind in ("obstacle", "around"):  # the other object lies on the first one's path
            assert blocks_path(s.start[0], s.goal[0], s.start[1], s.radii.sum())
    again = make_scenario(cell, kind, 2, CONFIG.distance_m)
    np.testing.assert_allclose(again.goal, make_scenario(cell, kind, 2, CONFIG.distance_m).goal)


def test_blocks_path_geometry():
    a, b = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    assert blocks_path(a, b, [0.5, 0.05], 0.1)
    assert not blocks_path(a, b, [0.5, 0.15], 0.1)  # beside the path
    assert not blocks_path(a, b, [0.1, 0.0], 0.1)  # at the mover, not between it and its goal
    assert not blocks_path(a, b, [1.2, 0.0], 0.1)  # beyond the goal


def test_metrics_on_a_hand_made_trajectory():
    # two objects; episode 1 stops after 2 pushes with both within 2 cm; episode 2 uses all 3 and
    # misses
    e1 = EpisodeRecord(
        "two_objects", "ocmpc", 0, np.array([[0.2, 0.1], [0.1, 0.05], [0.01, 0.015]]), [10.0, 30.0]
    )
    e2 = EpisodeRecord(
        "two_objects",
        "ocmpc",
        1,
        np.array([[0.2, 0.2], [0.1, 0.2], [0.04, 0.01], [0.03, 0.01]]),
        [20.0, 40.0, 50.0],
        refused_pushes=1,
    )
    row = summarise([e1, e2], steps=3, seed=0)
    assert row["episodes"] == 2 and row["seed"] == 0
    assert row["success_rate_2cm"] == 0.5  # e2's first object ends at 3 cm
    assert row["success_rate_5cm"] == 1.0
    assert row["mean_initial_distance_m"] == pytest.approx(0.175)
    assert row["mean_final_distance_m"] == pytest.approx((0.01 + 0.015 + 0.03 + 0.01) / 4)
    # e1 holds its last value for step 3
    expected = [(0.15 + 0.2) / 2, (0.075 + 0.15) / 2, (0.0125 + 0.025) / 2, (0.0125 + 0.02) / 2]
    np.testing.assert_allclose(row["distance_curve_m"], expected, atol=1e-5)
    assert row["pushes_mean"] == 2.5
    assert row["plan_ms_median"] == 30.0
    assert row["refused_pushes_mean"] == 0.5
    for key in (
        "scenario",
        "method",
        "episodes",
        "seed",
        "success_rate_2cm",
        "success_rate_5cm",
        "mean_initial_distance_m",
        "mean_final_distance_m",
        "distance_curve_m",
        "pushes_mean",
        "plan_ms_median",
    ):
        assert key in row
    with pytest.raises(ValueError):
        summarise([e1, EpisodeRecord("obstacle", "ocmpc", 0, np.zeros((2, 2)))], steps=3, seed=0)
    with pytest.raises(ValueError):
        e2.curve(steps=2)  # more pushes than steps


@pytest.mark.parametrize("method", benchmark.METHODS)
def test_every_method_runs_a_short_episode(cell, method):
    # eager rollouts (the benchmark's compiled one runs in the command-line test's workers);
    # the Flow pair's conv-net CEM with 20 samples, not 200 (~10 s a plan here)
    config = replace(CONFIG, compile=False,
                     samples=20 if method in ("flow", "flow_gt") else CONFIG.samples)
    bank = benchmark.ModelBank(config)
    scenario = make_scenario(cell, "two_objects", 3, config.distance_m)
    controller = benchmark.build_controller(method, cell, config, 0, bank)
    record, extras = benchmark.run_episode(
        cell, scenario, method, controller, steps=3, stop_m=0.01, keep_frames=True
    )
    assert record.distances_m.shape == (4, 2) and np.isfinite(record.distances_m).all()
    np.testing.assert_allclose(record.distances_m[0], scenario.distances_m(), atol=1e-9)
    assert len(record.plan_ms) == 3 and record.refused_pushes <= 3
    assert len(extras["frames"]) == 4 and len(extras["pushes_px"]) == 3
    np.testing.assert_allclose(
        record.distances_m[-1],
        np.linalg.norm(cell.poses()[:, :2] - scenario.goal[:, :2], axis=1),
        atol=1e-9,
    )
    if method in ("ocmpc", "no_interaction", "ocmpc_small", "no_interaction_small",
                  "no_correction", "imp_plan", "flow", "flow_gt"):
        assert len(extras["cem"]) == 3  # the CEM record of the first plan, for the samples figure


@pytest.mark.slow
def test_command_line_writes_rows_and_report(tmp_path, capsys):
    out = tmp_path / "bench.json"
    # a page written before: its text is replaced, the sections other targets wrote are kept
    (tmp_path / "results.md").write_text(
        "STALE-TEXT\n<!-- models_main -->\n### a table of bench-models\n<!-- /models_main -->\n")
    benchmark.main(
        [
            "--scenario",
            "one_object",
            "--method",
            "ocmpc,analytic_oracle",
            "--episodes",
            "2",
            "--steps",
            "2",
            "--workers",
            "2",
            "--json",
            str(out),
            "--figures",
            str(tmp_path),
            "--no-progress",
            "--no-compile",  # the same plans (test_fast_rollout); compiling in 2 workers: ~40 s
        ]
    )
    result = json.loads(out.read_text())
    assert [(r["scenario"], r["method"]) for r in result["rows"]] == [
        ("one_object", "ocmpc"),
        ("one_object", "analytic_oracle"),
    ]
    assert all(r["episodes"] == 2 and len(r["distance_curve_m"]) == 3 for r in result["rows"])
    assert len(result["episodes"]) == 4
    report = (tmp_path / "results.md").read_text()
    assert "| one_object | ocmpc | 2 |" in report and "one_object, ocmpc >= 95 %" in report
    assert "STALE-TEXT" not in report and report.count("### a table of bench-models") == 1
    assert report.index("<!-- models_main -->") > report.index("## Goals")
    assert (tmp_path / "results_distance.png").stat().st_size > 1000
    with pytest.raises(SystemExit, match="unknown method"):
        benchmark.main(["--method", "ocmpc,magic"])
    with pytest.raises(SystemExit, match="weights 'no/such' not found"):  # before any episode
        benchmark.main(["--method", "ocmpc", "--forward-model", "no/such", "--no-progress"])
    assert set(result["config"]["weights"]) == {"forward_in", "correction"}


def test_greedy_push_starts_off_the_object_and_heads_through_its_centre_to_the_goal(cell):
    from ocmpc_planner.baselines.greedy_push import GreedyPushPlanner

    scenario = make_scenario(cell, "one_object", 4, CONFIG.distance_m)
    planner = GreedyPushPlanner(cell.camera, cell.config.envelope)
    px = np.array([s.pixel for s in cell.object_states()])
    heights = np.array([o.height for o in cell.objects])
    planner.start(
        cell.render().rgb,
        px,
        cell.goal_image(scenario.goal),
        cell.camera.project(np.column_stack([scenario.goal[:, :2], heights])),
    )
    push, predicted, _ = planner.plan()
    centre, goal = scenario.start[0, :2], scenario.goal[0, :2]
    to_goal = (goal - centre) / np.linalg.norm(goal - centre)
    stroke = (push[1] - push[0]) / np.linalg.norm(push[1] - push[0])
    assert stroke @ to_goal > 0.99  # straight toward the goal
    assert (centre - push[0]) @ to_goal > 0  # from behind the object
    assert not cell.occupied(push[0])  # the finger can be lowered there
    cell.config.envelope.check(*push)
    before = cell.poses()[0, :2]
    assert cell.push(*push).executed
    moved = cell.poses()[0, :2] - before
    assert moved @ to_goal > 0.01  # and it does move the object toward its goal
    assert np.linalg.norm(predicted[0] - px[0]) > 1.0  # the naive model predicts motion too


def test_greedy_push_backs_off_after_a_push_that_moved_nothing(cell):
    from ocmpc_planner.baselines.greedy_push import GreedyPushPlanner

    scenario = make_scenario(cell, "one_object", 4, CONFIG.distance_m)
    planner = GreedyPushPlanner(cell.camera, cell.config.envelope)
    rgb = cell.render().rgb
    px = np.array([s.pixel for s in cell.object_states()])
    heights = np.array([o.height for o in cell.objects])
    planner.start(
        rgb, px, rgb, cell.camera.project(np.column_stack([scenario.goal[:, :2], heights]))
    )
    first, _, _ = planner.plan()
    planner.observe(
        rgb, px
    )  # as if the push had been refused: the same image, the object where it was
    second, _, _ = planner.plan()
    centre = scenario.start[0, :2]
    back = np.linalg.norm(second[0] - centre) - np.linalg.norm(first[0] - centre)
    assert back == pytest.approx(planner.config.backoff_m, abs=1e-6)


def test_a_cuda_device_without_one_is_refused():
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA device")
    with pytest.raises(SystemExit, match="no CUDA device"):
        benchmark.main(["--scenario", "one_object", "--method", "flow", "--episodes", "1",
                        "--device", "cuda", "--no-progress"])


def test_the_horizon_option_sets_both_searches(cell):
    """`--horizon`: the paper's CEM and the wider one on a stall plan sequences of that length."""
    config = replace(CONFIG, compile=False, horizon=3)
    bank = benchmark.ModelBank(config)
    controller = benchmark.build_controller("ocmpc", cell, config, 0, bank)
    assert controller.config.cem.horizon == controller.config.stall_cem.horizon == 3
    scenario = make_scenario(cell, "one_object", 3, config.distance_m)
    _, extras = benchmark.run_episode(cell, scenario, "ocmpc", controller, steps=1, stop_m=0.01,
                                      keep_frames=True)
    assert all(it["samples_px"].shape[:2] == (config.samples, 3) for it in extras["cem"])


def test_an_episode_log_resumes_a_run_and_refuses_other_settings(tmp_path, capsys):
    log = tmp_path / "episodes.jsonl"
    args = ["--scenario", "one_object", "--method", "analytic", "--steps", "2", "--workers", "1",
            "--no-progress", "--episode-log", str(log)]
    benchmark.main([*args, "--episodes", "1", "--json", str(tmp_path / "first.json")])
    first = json.loads((tmp_path / "first.json").read_text())
    header, episode = log.read_text().splitlines()  # the settings, one episode
    assert set(json.loads(header)["settings"]["weights"]) == {"correction"}  # what analytic uses
    with log.open("a") as f:
        f.write('{"scenario": "one_object", "method": "anal')  # a run killed mid-line
    benchmark.main([*args, "--episodes", "2", "--json", str(tmp_path / "second.json")])
    second = json.loads((tmp_path / "second.json").read_text())
    assert "was cut off" in capsys.readouterr().err
    assert second["config"]["episodes_from_log"] == 1
    assert second["rows"][0]["episodes"] == 2
    assert second["episodes"][0] == first["episodes"][0]  # read back, not rerun
    assert len(log.read_text().splitlines()) == 3 and log.read_text().endswith("\n")
    with pytest.raises(SystemExit, match="other settings: steps 2 there, 3 now"):
        benchmark.main([*args[:4], "--steps", "3", *args[6:], "--episodes", "2"])
    lines = log.read_text().splitlines()  # the weights retrained since: another digest
    settings = json.loads(lines[0])
    settings["settings"]["weights"]["correction"] = "0" * 16
    log.write_text("\n".join([json.dumps(settings), *lines[1:]]) + "\n")
    with pytest.raises(SystemExit, match="other settings: weights"):
        benchmark.main([*args, "--episodes", "2"])
    # with --figures the episode drawn for them runs again (the log keeps no frames); the others
    # are read back
    figures_log, figures = tmp_path / "figures.jsonl", tmp_path / "figures"
    with_figures = [*args[:-1], str(figures_log), "--episodes", "2", "--figures", str(figures)]
    benchmark.main([*with_figures, "--json", str(tmp_path / "third.json")])
    benchmark.main([*with_figures, "--json", str(tmp_path / "fourth.json")])
    fourth = json.loads((tmp_path / "fourth.json").read_text())
    assert fourth["config"]["episodes_from_log"] == 1 and fourth["rows"][0]["episodes"] == 2
    assert (figures / "results_strip_one_object.png").stat().st_size > 1000


def test_the_benchmarks_planner_defaults_are_the_planners():
    """BenchmarkConfig repeats the planner's defaults as literals (benchmark.py keeps torch out of
    its imports): they must be the planner node's, or the benchmark measures another planner."""
    from ocmpc_planner.cem import CEMConfig
    from ocmpc_planner.mpc import MPCConfig

    cem, mpc = CEMConfig(), MPCConfig()
    assert (CONFIG.samples, CONFIG.horizon, CONFIG.fresh_fraction, CONFIG.chain_fraction) == (
        cem.samples, cem.horizon, cem.fresh_fraction, cem.chain_fraction)
    assert (CONFIG.keep_out_margin_m, CONFIG.stall_steps, CONFIG.horizon_cost,
            CONFIG.feature_weight, CONFIG.tool_weight) == (
        mpc.keep_out_margin_m, mpc.stall_steps, mpc.horizon_cost, mpc.feature_weight,
        mpc.tool_weight)


def test_one_registry_names_each_methods_weights_and_the_cli_reads_it(capsys):
    from ocmpc_evaluation.methods import METHODS, WEIGHTS, ModelBank

    bank = ModelBank(benchmark.BenchmarkConfig())
    for name, method in METHODS.items():  # the episode log's digests: exactly what it plans with
        assert set(bank.digests([name])) == set(method.weights) <= set(WEIGHTS), name
    assert [m for m, spec in METHODS.items() if spec.oracle] == ["analytic_oracle"]
    with pytest.raises(SystemExit):
        benchmark.main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert all(f"{name} ({m.summary})" in help_text for name, m in METHODS.items())


def test_success_intervals_and_the_moved_column():
    from ocmpc_evaluation.results_report import format_table, wilson_interval

    assert np.allclose(wilson_interval(50, 100), (0.4038, 0.5962), atol=1e-4)
    assert np.allclose(wilson_interval(0, 10), (0.0, 0.2775), atol=1e-4)
    assert np.allclose(wilson_interval(100, 100), (0.9630, 1.0), atol=1e-4)
    row = {"scenario": "around", "method": "ocmpc", "episodes": 100, "success_rate_2cm": 0.5,
           "success_rate_5cm": 0.7, "mean_initial_distance_m": 0.1, "mean_final_distance_m": 0.05,
           "pushes_mean": 30.0, "plan_ms_median": 20.0, "max_displacement_median_m": [0.2, 0.012]}
    assert "| 40-60 % | 0.200 / 0.012 |" in format_table([row])
    del row["max_displacement_median_m"]  # episodes logged before it was recorded
    assert format_table([row]).endswith("| 40-60 % | - |")


def test_a_skipped_step_adds_no_row_to_the_record(cell):
    """A plan that fails (every sample out, say) moves nothing: the record keeps one row per
    push, so an episode never has more rows than its push budget allows."""
    scenario = make_scenario(cell, "one_object", 3, CONFIG.distance_m)

    class FailsEveryOtherPlan:
        calls = 0

        def start(self, *a):
            pass

        def plan(self):
            self.calls += 1
            if self.calls % 2:
                raise RuntimeError("every sampled push sequence had a non-finite cost")
            return np.array([[0.45, -0.2], [0.47, -0.2]]), None, None  # an empty corner

        def observe(self, *a):
            pass

        def estimated_distances_m(self):
            return np.array([1.0])

    record, _ = benchmark.run_episode(cell, scenario, "analytic", FailsEveryOtherPlan(),
                                      steps=3, stop_m=0.01)
    assert record.pushes == 3 and record.distances_m.shape == (4, 1)
    assert len(record.plan_ms) == 6  # every plan is timed, the failed ones too
