"""`ros2 run ocmpc_evaluation bench_cell`: how fast the simulated cell pushes and renders.

Prints frames/s of each render mode at the training resolution and at 640x480, pushes/s of the
physics alone, and pushes/s with one RGB frame per push (what data collection does) in 1 process
and in `--workers` processes, so the ratio against the single-process baseline is measured in one
run. Pushes are random strokes towards random objects, as in random-push data collection.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

from ocmpc_sim_bridge.push_cell import CellConfig, PushCell
from ocmpc_sim_bridge.push_sampling import random_push

from .measurement_doc import MeasurementLog


def _run_pushes(
    size: tuple[int, int], n_pushes: int, render: bool, seed: int, pushes_per_reset: int = 60
) -> float:
    """Pushes per second of one process (each reset counts inside the timing)."""
    cell = PushCell(CellConfig(image_width=size[0], image_height=size[1]))
    rng = np.random.default_rng(seed)
    cell.reset(seed, n_objects=2)
    t0 = time.perf_counter()
    for i in range(n_pushes):
        if i and i % pushes_per_reset == 0:
            cell.reset(seed + i, n_objects=2)
        cell.push(*random_push([o.xy for o in cell.object_states()], cell.config.envelope, rng))
        if render:
            cell.render(depth=False, segmentation=False)
    rate = n_pushes / (time.perf_counter() - t0)
    cell.close()
    return rate


def _frames_per_s(size: tuple[int, int], depth: bool, segmentation: bool, n: int = 200) -> float:
    cell = PushCell(CellConfig(image_width=size[0], image_height=size[1]))
    cell.reset(0, n_objects=2)
    cell.render()
    t0 = time.perf_counter()
    for _ in range(n):
        cell.render(depth=depth, segmentation=segmentation)
    rate = n / (time.perf_counter() - t0)
    cell.close()
    return rate


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pushes", type=int, default=600, help="pushes per measurement (default 600)")
    ap.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 2,
        help="parallel processes (default: cores)",
    )
    ap.add_argument(
        "--size",
        type=int,
        nargs=2,
        default=(128, 128),
        metavar=("W", "H"),
        help="training resolution (default 128 128)",
    )
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    args = ap.parse_args(argv)
    log = MeasurementLog(
        "bench_cell", "Simulated cell: rendering and pushing (`make bench-cell`)", argv
    )
    os.environ.setdefault("MUJOCO_GL", "egl")
    train, full = tuple(args.size), (640, 480)
    log.print(f"cell benchmark: {os.cpu_count()} cores, MUJOCO_GL={os.environ['MUJOCO_GL']}")
    for size in (train, full):
        for depth, seg, name in (
            (False, False, "rgb"),
            (True, False, "rgb+depth"),
            (True, True, "rgb+depth+seg"),
        ):
            log.print(
                f"  render {size[0]}x{size[1]} {name:14s} {_frames_per_s(size, depth, seg):8.1f} "
                "frames/s"
            )
    physics = _run_pushes(train, args.pushes, render=False, seed=1)
    log.print(f"  push physics only (1 process)    {physics:8.1f} pushes/s")
    single = _run_pushes(train, args.pushes, render=True, seed=2)
    log.print(f"  push + rgb {train[0]}x{train[1]} (1 process)  {single:8.1f} pushes/s")
    ctx = mp.get_context("spawn")  # each worker needs its own GL context
    t0 = time.perf_counter()
    with ctx.Pool(args.workers) as pool:
        pool.starmap(
            _run_pushes, [(train, args.pushes, True, 10 + w) for w in range(args.workers)]
        )
    parallel = args.workers * args.pushes / (time.perf_counter() - t0)
    log.print(
        f"  push + rgb {train[0]}x{train[1]} ({args.workers} processes) {parallel:8.1f} pushes/s "
        f"(x{parallel / single:.2f} the single process, incl. worker start-up)"
    )
    log.print(
        f"  => 600k pushes (the paper's synthetic set) take ~{600_000 / parallel / 60:.0f} min "
        "here"
    )
    log.write(args.doc)


if __name__ == "__main__":
    main()
