"""`ros2 run ocmpc_evaluation benchmark`: the paper's closed-loop evaluation (section 4.2-4.4), in
process.

Each episode lays out a scenario (`scenarios.py`), hands the controller the start image with the
known centres and the goal image with the goal centres, then only new camera images after each
push (the `analytic_oracle` ceiling alone gets the true centres every step). It ends when the
controller's own estimate has every object within --stop-m of its goal, or after --steps pushes.
Metrics come from the simulator's ground truth (`episode_metrics.py`). The controllers are the
same cores the nodes use. Episodes run in --workers processes (each its own MuJoCo cell and GL
context), one torch thread each.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ocmpc_sim_bridge.cell_scene import SHAPES

from .episode_metrics import EpisodeRecord, summarise
from .methods import METHODS, ModelBank, Setting
from .results_report import format_table, load_supplements, write_report
from .scenarios import SCENARIOS, Scenario, make_scenario


@dataclass(frozen=True)
class BenchmarkConfig:
    steps: int = 60
    camera: str = "model"  # the cell's camera preset (frames go through the model view)
    noise: str = "none"  # sensor noise preset
    # the longest single push (the envelope's, as in the training data)
    push_length_m: float = 0.05
    # Goals 15 x 1.5 cm away: 1.5 cm is how far a push moves an object on average in the training
    # data
    # (moving pushes, data/sim_l12). 15 x the 5 cm maximum (0.75 m) does not fit the 0.44 m table;
    # see
    # docs/results.md for the literal protocol run with 1.5 cm pushes.
    distance_m: float = 0.225
    stop_m: float = 0.01  # a controller whose estimate has every object this close stops
    shapes: tuple[str, ...] = ("l",)
    # weights: a path (relative to the working directory), else the same name shipped with the
    # packages
    forward_model: str = "models/forward_in"
    no_in_model: str = "models/forward_no_in"
    # the forward models trained on 21x less data (issue 27), kept to compare with
    forward_small_model: str = "models/forward_in_small"
    no_in_small_model: str = "models/forward_no_in_small"
    correction_model: str = "models/correction"
    implicit_model: str = "models/imp_plan"
    inverse_model: str = "models/imp_inv"
    flow_model: str = "models/flow"
    flow_gt_model: str = "models/flow_gt"
    feature_weight: float = 100.0
    horizon_cost: str = "all_steps"
    fresh_fraction: float = 0.5
    chain_fraction: float = 0.5  # as CEMConfig: share of the fresh samples that are chains
    keep_out_margin_m: float = 0.01  # ocmpc family: planned this much clear of the keep-out radius
    tool_weight: float = 0.3  # ocmpc family: MPCConfig.tool_weight (tools to their pushing poses)
    shorten_strokes: bool = True  # ocmpc family: MPCConfig.shorten_strokes (keep-out)
    samples: int = 200  # CEM samples per iteration (the paper's; fewer: a quick look)
    horizon: int = 5  # pushes per planned sequence (the paper's), both searches
    stall_steps: int = 3  # plans without progress before the wider search (0: never)
    turn_goals: bool = False  # goal yaw drawn at random instead of kept
    # the tracker also snaps estimates to segmentation detections (as the node can)
    associate: bool = False
    compile: bool = True  # torch.compile the ocmpc family's fast rollout (as the planner node)
    torch_threads: int = 1  # per worker: the workers share the cores
    robot: str = "finger"  # "sawyer": each push executed by the simulated arm (IK, trajectory)
    device: str = "cpu"  # torch device of the Flow baselines' controllers (the costly CEM)


@dataclass(frozen=True)
class Job:
    scenario: str
    method: str
    seed: int
    keep_frames: bool = False  # for the figures: every frame and the first CEM record

    @property
    def key(self) -> tuple[str, str, int]:
        """The episode log's key: (scenario, method, seed)."""
        return self.scenario, self.method, self.seed


def make_cell(config: BenchmarkConfig):
    """A cell with the benchmark's camera whose push envelope (the executor's check) has the
    benchmark's longest push."""
    from ocmpc_sim_bridge.push_cell import CellConfig, PushCell

    envelope = replace(CellConfig().envelope, max_length_m=config.push_length_m)
    return PushCell(sim_camera(config).cell_config(CellConfig(envelope=envelope,
                                                              robot=config.robot)))


def sim_camera(config: BenchmarkConfig):
    from ocmpc_sim_bridge.camera_presets import SimCamera
    from ocmpc_sim_bridge.sensor_noise import noise_preset

    return SimCamera(config.camera, noise=noise_preset(config.noise), noise_name=config.noise)


class CellSensor:
    """What a controller sees of the cell, as through the graph: the camera preset's frames with
    sensor noise, cut to the model view that the told (mis-calibrated) camera defines."""

    def __init__(self, cell, camera, seed: int) -> None:
        from ocmpc_core.camera_model import CameraModel
        from ocmpc_core.model_view import ModelView

        full = cell.camera
        told = CameraModel(
            full.K, full.width, full.height, camera.told_extrinsics(full.T_base_camera)
        )
        self.view = ModelView.for_camera(told)
        self.camera = self.view.view_camera  # what the controllers work in
        self.sim, self.rng = camera, np.random.default_rng(seed)

    def see(self, rgb: np.ndarray) -> np.ndarray:
        return self.view.image(self.sim.sensor_frame(rgb, None, self.rng)[0])


# ---- one worker process's state
# ----------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(config: BenchmarkConfig) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    torch.set_num_threads(config.torch_threads)
    _WORKER.update(config=config, cell=make_cell(config), bank=ModelBank(config))


def keep_out_radius_m(cell, scenario: Scenario) -> float:
    """The keep-out radius for a scenario's keep-out objects: the largest one's bounding radius,
    the finger's radius and 5 mm."""
    radii = [cell.objects[k].bounding_radius for k in scenario.keep_out] or [0.0]
    return max(radii) + cell.config.finger_radius_m + 0.005


def build_controller(method: str, cell, config: BenchmarkConfig, seed: int, bank: ModelBank,
                     sensor: CellSensor | None = None, scenario: Scenario | None = None):
    """The controller for `method` (the `methods.METHODS` registry), over the cell's camera and
    push envelope, told the scenario's keep-out objects."""
    from ocmpc_planner.cem import CEMConfig
    from ocmpc_planner.mpc import MPCConfig

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    sensor = sensor or CellSensor(cell, sim_camera(config), seed)
    mpc_config = MPCConfig(
        CEMConfig(samples=config.samples, fresh_fraction=config.fresh_fraction,
                  chain_fraction=config.chain_fraction, horizon=config.horizon),
        stall_cem=replace(MPCConfig().stall_cem, chain_fraction=config.chain_fraction,
                          horizon=config.horizon),
        feature_weight=config.feature_weight,
        horizon_cost=config.horizon_cost,
        stall_steps=config.stall_steps,
        compile=config.compile,
        **({"keep_out": scenario.keep_out, "keep_out_radius_m": keep_out_radius_m(cell, scenario),
            "keep_out_margin_m": config.keep_out_margin_m,
            "shorten_strokes": config.shorten_strokes}
           if scenario is not None and scenario.keep_out else {}),
        goal_objects=scenario.goal_objects if scenario is not None else (),
        tool_weight=config.tool_weight,
    )
    return METHODS[method].build(Setting(sensor.camera, cell.config.envelope, mpc_config, seed,
                                         bank, config))


def run_episode(
    cell,
    scenario: Scenario,
    method: str,
    controller,
    steps: int,
    stop_m: float,
    keep_frames: bool = False,
    detect: bool = False,
    sensor: CellSensor | None = None,
) -> tuple[EpisodeRecord, dict]:
    """One closed-loop episode from the cell's current (start) layout; returns its record and
    figure extras.

    `detect`: segment every new image (saturation) and hand the detections to the controller's
    tracker.
    """
    from ocmpc_perception.segmentation import SegmentationConfig, detect_objects
    from ocmpc_planner.episode import EpisodeConfig, PlannedPush, PushEpisode, Report

    oracle = METHODS[method].oracle
    heights = np.array([o.height for o in cell.objects])
    sensor = sensor or CellSensor(cell, sim_camera(BenchmarkConfig()), scenario.seed)
    cam = sensor.camera

    def true_state() -> tuple[np.ndarray, np.ndarray]:
        xy = np.array([s.xy for s in cell.object_states()])
        top = np.column_stack([xy, cell.config.table_z + heights])
        return np.linalg.norm(xy - scenario.goal[:, :2], axis=1), cam.project(top)

    rgb = sensor.see(cell.render(depth=False, segmentation=False).rgb)
    goal_rgb = sensor.see(cell.goal_image(scenario.goal))
    goal_px = cam.project(np.column_stack([scenario.goal[:, :2], heights]))
    distances, centres_px = true_state()
    episode = PushEpisode(controller, EpisodeConfig(success_m=stop_m, max_steps=steps,
                                                    goal_objects=scenario.goal_objects))
    episode.start(rgb, centres_px, goal_rgb, goal_px)
    record = EpisodeRecord(scenario.kind, method, scenario.seed, [distances],
                           goal_objects=scenario.goal_objects)
    start_xy = np.array([o.xy for o in cell.object_states()])
    farthest = np.zeros(len(start_xy))
    radius = keep_out_radius_m(cell, scenario)
    extras: dict = {"frames": [rgb], "goal": goal_rgb, "pushes_px": []} if keep_frames else {}
    while not episode.finished:
        t0 = time.perf_counter()
        outcome = episode.plan()
        record.plan_ms.append(1000 * (time.perf_counter() - t0))
        if isinstance(outcome, Report) and episode.finished:
            break  # non-finite plans ended the episode
        planned = outcome if isinstance(outcome, PlannedPush) else None  # None: a skipped step
        executed = False
        if planned is not None and _breaks_keep_out(cell, scenario, radius, planned.push):
            record.refused_pushes += 1  # refused as an executor would: the push did not happen
        elif planned is not None:
            pushed = cell.push(planned.push[0], planned.push[1])
            executed = pushed.executed
            record.refused_pushes += not executed
            if executed and cell.last_execution is not None:  # the arm did it
                record.arm_link_contacts += cell.last_execution.link_contacts
                record.robot_s += cell.last_execution.duration_s
        # a push that did not happen has no prediction to correct (the tracker node drops it on a
        # `not executed` / `rejected` answer too: push_window.py)
        predicted = planned.predicted_px if executed else None
        rgb = sensor.see(cell.render(depth=False, segmentation=False).rgb)
        distances, centres_px = true_state()
        xy = np.array([o.xy for o in cell.object_states()])
        farthest = np.maximum(farthest, np.linalg.norm(xy - start_xy, axis=1))
        if oracle:
            episode.set_observation(rgb, centres_px)
        elif detect:
            found = detect_objects(rgb, SegmentationConfig())
            episode.observe(rgb, predicted, np.array([d.pixel for d in found]).reshape(-1, 2))
        else:
            episode.observe(rgb, predicted)
        if planned is not None:  # a row per push (a skipped step moved nothing)
            record.distances_m.append(distances)
        if keep_frames and planned is not None:
            cem = planned.record
            extras["frames"].append(rgb)
            extras["pushes_px"].append(cam.project(np.column_stack([planned.push, np.zeros(2)])))
            if cem is not None and "cem" not in extras:
                extras["cem"] = [
                    {
                        "samples_px": cam.project(
                            np.column_stack(
                                [h["samples"].reshape(-1, 2), np.zeros(h["samples"].size // 2)]
                            )
                        ).reshape(h["samples"].shape),
                        "elites": h["elites"],
                    }
                    for h in cem.history
                ]
                extras["cem_frame"] = extras["frames"][-2]
    record.distances_m = np.array(record.distances_m)
    record.max_displacement_m = farthest.tolist()
    return record, extras


def _breaks_keep_out(cell, scenario: Scenario, radius_m: float, push: np.ndarray) -> bool:
    """The world's check (the executors'): does the push come within `radius_m` of where a
    keep-out object truly is?"""
    if not scenario.keep_out:
        return False
    from ocmpc_core.keep_out import KeepOut

    xy = np.array([cell.object_states()[k].xy for k in scenario.keep_out])
    return not bool(KeepOut(xy, radius_m).clear(push[0], push[1]))


def _run_job(job: Job) -> tuple[Job, EpisodeRecord | None, dict, str]:
    cell, config = _WORKER["cell"], _WORKER["config"]
    try:
        scenario = make_scenario(
            cell,
            job.scenario,
            job.seed,
            config.distance_m,
            config.shapes,
            turn_goals=config.turn_goals,
        )
    except RuntimeError as e:
        return job, None, {}, str(e)
    sensor = CellSensor(cell, sim_camera(config), job.seed)  # one per episode: its noise stream
    controller = build_controller(job.method, cell, config, job.seed, _WORKER["bank"], sensor,
                                  scenario)
    record, extras = run_episode(
        cell,
        scenario,
        job.method,
        controller,
        config.steps,
        config.stop_m,
        job.keep_frames,
        detect=config.associate,
        sensor=sensor,
    )
    return job, record, extras, ""


def _choices(text: str, allowed: tuple[str, ...], what: str) -> list[str]:
    items = list(allowed) if text == "all" else [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise SystemExit(
            f"benchmark: unknown {what} {', '.join(bad) or repr(text)}; "
            f"choose from {', '.join(allowed)} (comma-separated) or all"
        )
    return items


class Finished(NamedTuple):
    """One job's end: its record, or why there is none. `task_failed`: the episode's task died
    or raised on a Ray cluster (not logged as skipped, so a resumed run tries it again), unlike a
    scenario that could not be laid out for the seed."""

    job: Job
    record: EpisodeRecord | None
    extras: dict
    error: str
    task_failed: bool = False


def run(jobs: list[Job], config: BenchmarkConfig, workers: int, progress: bool = True,
        ray_address: str | None = None, digests: dict[str, str] | None = None,
        ray_cpus: int | None = None) -> Iterator[Finished]:
    """Run the jobs in this process, in `workers` processes, or as Ray tasks (`ray_address`:
    "local" or a cluster's; `cluster_episodes`); yields one `Finished` per job in completion
    order."""
    from tqdm import tqdm

    bar = tqdm(
        total=len(jobs),
        desc="benchmark episodes",
        unit="ep",
        disable=not progress,
        file=sys.stderr,
    )
    pool = None
    if ray_address is not None:
        from . import cluster_episodes

        results = (
            out if out is not None else
            Finished(job, None, {}, f"failed on the cluster: {why}", task_failed=True)
            for job, out, why in cluster_episodes.run(
                jobs, config, ray_address, digests or {}, _init_worker, _run_job, ray_cpus))
    elif workers <= 1:
        _init_worker(config)
        results = map(_run_job, jobs)
    else:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(workers, _init_worker, (config,))
        results = pool.imap_unordered(_run_job, jobs)
    try:
        for out in results:
            bar.update(1)
            yield out if isinstance(out, Finished) else Finished(*out)
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario", default="one_object", help=f"{'|'.join(SCENARIOS)}, comma-separated, or all"
    )
    ap.add_argument(
        "--method", default="ocmpc", help="comma-separated, or all: " + "; ".join(
            f"{name} ({m.summary})" for name, m in METHODS.items())
    )
    ap.add_argument("--episodes", type=int, default=10, help="episodes per (scenario, method)")
    ap.add_argument(
        "--seed",
        type=int,
        default=0,
        help="episode i uses scenario seed S + i (same for every method)",
    )
    ap.add_argument("--steps", type=int, default=60, help="push budget per episode")
    ap.add_argument(
        "--shapes",
        default="l",
        help=f"object shapes drawn from, comma-separated: {'|'.join(SHAPES)}",
    )
    ap.add_argument(
        "--push-length",
        type=float,
        default=BenchmarkConfig.push_length_m,
        help="longest single push (m), default the envelope's",
    )
    ap.add_argument(
        "--distance",
        type=float,
        default=BenchmarkConfig.distance_m,
        help="start-to-goal distance of every object (m)",
    )
    ap.add_argument("--stop-m", type=float, default=BenchmarkConfig.stop_m)
    ap.add_argument(
        "--feature-weight", type=float, default=BenchmarkConfig.feature_weight, help="lambda"
    )
    ap.add_argument(
        "--horizon-cost", choices=("final", "all_steps"), default=BenchmarkConfig.horizon_cost
    )
    ap.add_argument(
        "--fresh-fraction",
        type=float,
        default=BenchmarkConfig.fresh_fraction,
        help="share of warm-started CEM samples drawn around the objects",
    )
    ap.add_argument(
        "--chain-fraction",
        type=float,
        default=BenchmarkConfig.chain_fraction,
        help="share of the CEM's samples around the objects that are chained pushes",
    )
    ap.add_argument(
        "--horizon",
        type=int,
        default=BenchmarkConfig.horizon,
        help="pushes per planned sequence (default: the paper's 5)",
    )
    ap.add_argument(
        "--keep-out-margin",
        type=float,
        default=BenchmarkConfig.keep_out_margin_m,
        help="ocmpc family: plan this much (m) clear of the executors' keep-out radius",
    )
    ap.add_argument(
        "--no-shorten",
        action="store_true",
        help="ocmpc family: drop sampled pushes that enter a keep-out radius instead of "
             "ending them at it",
    )
    ap.add_argument(
        "--tool-weight",
        type=float,
        default=BenchmarkConfig.tool_weight,
        help="ocmpc family: weight of the tools' distance to their pushing poses (0: off)",
    )
    ap.add_argument(
        "--stall-steps",
        type=int,
        default=BenchmarkConfig.stall_steps,
        help="ocmpc: plans without progress before the wider CEM search (0: never widen)",
    )
    ap.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=BenchmarkConfig.compile,
        help="torch.compile the planning rollout in each worker (default on; same plans)",
    )
    ap.add_argument(
        "--associate",
        action="store_true",
        help="ocmpc-family trackers also snap to segmentation detections (the tracker node's "
        "option)",
    )
    ap.add_argument(
        "--turn-goals", action="store_true", help="goal orientations at random (default: kept)"
    )
    ap.add_argument(
        "--camera",
        default="model",
        help="camera preset: model (128 px), kinect2_qhd, "
        "kinect2_hd, kinect2_sd; frames go through the model view",
    )
    ap.add_argument("--noise", default="none", help="sensor noise: none or kinect2")
    ap.add_argument("--robot", choices=("finger", "sawyer"), default="finger",
                    help="who executes the pushes: the floating finger (default, fast) or the "
                    "simulated Sawyer (IK, joint trajectory, physics: ~0.3 s a push)")
    ap.add_argument("--forward-model", default=BenchmarkConfig.forward_model, metavar="STEM",
                    help="the forward model ocmpc and no_correction plan with (e.g. "
                    "models/forward_in_recorded, fine-tuned on pushes recorded through the graph)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument(
        "--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
        help="run each episode as a Ray task: on a new local Ray instance, or on the cluster at "
        "ADDRESS (auto, host:port, ray://host:port); needs ray (docs/cluster.md)")
    ap.add_argument("--ray-cpus", type=int, default=None,
                    help="with --ray and no address: CPUs of the local instance (default all)")
    ap.add_argument(
        "--threads",
        type=int,
        default=BenchmarkConfig.torch_threads,
        help="torch intra-op threads per worker (default 1; --workers 1 --threads 2 gives one "
        "episode at a time both cores, as the planner node has them)",
    )
    ap.add_argument("--json", default=None, help="write rows (and every episode) to this file")
    ap.add_argument(
        "--episode-log",
        default=None,
        metavar="JSONL",
        help="append each finished episode to this file and skip the episodes already in it "
        "(resume a stopped run; refused when its settings differ)",
    )
    ap.add_argument(
        "--figures", default=None, help="also write the figures and results.md into this folder"
    )
    ap.add_argument(
        "--supplement",
        action="append",
        default=[],
        metavar="TITLE=JSON",
        help="with --figures: add the table of an earlier run's --json under this title "
        "(repeatable)",
    )
    ap.add_argument("--device", default="cpu",
                    help="torch device of the Flow baselines' controllers, e.g. cuda")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    if a.device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise SystemExit("benchmark: --device cuda asked for but torch sees no CUDA device")

    supplements = load_supplements(a.supplement)
    scenarios = _choices(a.scenario, SCENARIOS, "scenario")
    methods = _choices(a.method, tuple(METHODS), "method")
    shapes = tuple(_choices(a.shapes, SHAPES, "shape"))
    if (min(a.episodes, a.steps, a.workers, a.threads) < 1 or a.push_length <= 0
            or a.distance <= 0):
        raise SystemExit(
            "benchmark: --episodes, --steps, --workers, --threads, --push-length and --distance "
            "must be positive"
        )
    from ocmpc_sim_bridge.camera_presets import PRESETS as CAMERAS
    from ocmpc_sim_bridge.sensor_noise import PRESETS as NOISES

    camera = _choices(a.camera, tuple(CAMERAS), "camera")
    noise = _choices(a.noise, tuple(NOISES), "noise")
    if len(camera) != 1 or len(noise) != 1:
        raise SystemExit("benchmark: --camera and --noise take one value each")
    config = BenchmarkConfig(
        camera=camera[0],
        noise=noise[0],
        steps=a.steps,
        push_length_m=a.push_length,
        distance_m=a.distance,
        stop_m=a.stop_m,
        shapes=shapes,
        feature_weight=a.feature_weight,
        horizon_cost=a.horizon_cost,
        fresh_fraction=a.fresh_fraction,
        chain_fraction=a.chain_fraction,
        keep_out_margin_m=a.keep_out_margin,
        tool_weight=a.tool_weight,
        shorten_strokes=not a.no_shorten,
        horizon=a.horizon,
        stall_steps=a.stall_steps,
        turn_goals=a.turn_goals,
        associate=a.associate,
        compile=a.compile,
        torch_threads=a.threads,
        robot=a.robot,
        device=a.device,
        forward_model=a.forward_model,
    )
    # seed-major: a run stopped part-way has the same seeds in every (scenario, method) cell
    jobs = [
        Job(s, m, a.seed + i, keep_frames=a.figures is not None and i == 0)
        for i in range(a.episodes)
        for s in scenarios
        for m in methods
    ]
    from ocmpc_models.weights_file import WeightsError

    try:  # every weights file the methods plan with, before any episode starts
        weights = ModelBank(config).digests(methods)
    except WeightsError as e:
        raise SystemExit(f"benchmark: {e}") from None
    log = None
    if a.episode_log:
        from .episode_log import EpisodeLog

        try:
            settings = {**config.__dict__, "shapes": list(shapes), "weights": weights}
            log = EpisodeLog(a.episode_log, settings)
        except ValueError as e:
            raise SystemExit(f"benchmark: {e}") from None
        # an episode drawn for the figures runs again: the log keeps no frames
        rerun = {j.key for j in jobs if j.keep_frames}
        logged = [j for j in jobs if j.key in log and j.key not in rerun]
        jobs = [j for j in jobs if j.key not in log or j.key in rerun]
        print(f"benchmark: {len(logged)} episode(s) already in {a.episode_log}, "
              f"{len(jobs)} to run", file=sys.stderr)
    print(
        f"benchmark: {len(scenarios)} scenario(s) x {len(methods)} method(s) x {a.episodes} "
        "episode(s), "
        f"goals {config.distance_m:.3f} m away, pushes up to {a.push_length:.3f} m, "
        f"{a.steps} steps, "
        + (f"Ray tasks on {a.ray}" if a.ray else f"{a.workers} worker(s)")
        + f", pushes by the {a.robot}",
        file=sys.stderr,
    )
    t0 = time.perf_counter()
    records: dict[tuple[str, str], list[EpisodeRecord]] = {}
    extras: dict[tuple[str, str], dict] = {}
    errors: list[str] = []
    if log is not None:
        for (s, m, seed), record in log.records.items():
            if (s, m, seed) in rerun:
                continue
            if s in scenarios and m in methods and a.seed <= seed < a.seed + a.episodes:
                records.setdefault((s, m), []).append(record)
        errors += [f"{s} seed {seed}: {why}" for (s, m, seed), why in log.skipped.items()
                   if m in methods and s in scenarios and a.seed <= seed < a.seed + a.episodes]
    from ocmpc_core.ray_tasks import ClusterError

    try:
        for job, record, extra, error, task_failed in run(
            jobs, config, a.workers, not a.no_progress, a.ray, weights, a.ray_cpus
        ):
            if record is None:
                who = f"{job.scenario} {job.method}" if task_failed else job.scenario
                errors.append(f"{who} seed {job.seed}: {error}")
                if log is not None and not task_failed:
                    log.skip((job.scenario, job.method, job.seed), error)
                continue
            if log is not None:
                log.add(record)
            records.setdefault((job.scenario, job.method), []).append(record)
            if extra:
                extras[(job.scenario, job.method)] = extra
    except ClusterError as e:
        raise SystemExit(f"benchmark: {e}") from None
    rows = [
        summarise(sorted(records[(s, m)], key=lambda r: r.seed), a.steps, a.seed)
        for s in scenarios
        for m in methods
        if (s, m) in records
    ]
    wall = time.perf_counter() - t0
    print(format_table(rows))
    print(
        f"wall time {wall / 60:.1f} min; {len(errors)} scenario(s) skipped"
        + "".join(f"\n  {e}" for e in errors)
    )
    result = {
        "config": {
            **config.__dict__,
            "shapes": list(shapes),
            "episodes": a.episodes,
            "seed": a.seed,
            "workers": a.workers,
            "ray": a.ray,
            "wall_time_s": round(wall, 1),  # this run's; episodes from the log not counted
            "episodes_from_log": len(logged) if log is not None else 0,
            "weights": weights,  # sha256 prefixes of the weights files planned with
            "cpu_count": os.cpu_count(),
            "command": shlex.join(["benchmark", *(argv if argv is not None else sys.argv[1:])]),
        },
        "rows": rows,
        "skipped": errors,
        "episodes": [
            r.to_json()
            for key in sorted(records)
            for r in sorted(records[key], key=lambda r: r.seed)
        ],
    }
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(result, indent=1))
        print(f"wrote {a.json}")
    if a.figures:
        write_report(result, extras, Path(a.figures), supplements)


if __name__ == "__main__":
    main()
