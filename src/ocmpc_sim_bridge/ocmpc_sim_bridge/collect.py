"""`ros2 run ocmpc_sim_bridge collect`: random-push videos from the simulated cell, in HDF5 shards.

The paper collects 10k videos x 60 pushes of two random L-shapes (600k pushes). The defaults
here, 1000 videos x 30 pushes of 1-2 objects (30k pushes, ~2 min on 2 cores at ~400 pushes/s),
fit this 2-core CPU machine; pass --videos/--steps for more. Video v is fully determined by
(--seed, v), so an interrupted run resumes (same command) by redoing only incomplete shards; see
push_dataset for the schema.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ocmpc_core.push_dataset import (
    DatasetError,
    complete_shards,
    shard_path,
    write_meta,
    write_shard,
)
from ocmpc_perception.background_subtraction import foreground_mask
from ocmpc_recording.appendix_a import appendix_a_push

from .cell_scene import SHAPES
from .push_cell import CellConfig, PushCell
from .push_sampling import random_push

_cell: PushCell | None = None  # one per worker process (each owns a GL context)


def _video_rngs(seed: int, video: int) -> tuple[int, np.random.Generator]:
    seq = np.random.SeedSequence([seed, video])
    scene_seed = int(seq.generate_state(1)[0])
    return scene_seed, np.random.default_rng(seq.spawn(1)[0])


def collect_video(cell: PushCell, video: int, args: dict) -> dict:
    """One video of `args['steps']` random pushes; arrays as in the push_dataset schema."""
    scene_seed, rng = _video_rngs(args["seed"], video)
    objects = args["objects"][video % len(args["objects"])]
    cell.reset(scene_seed, n_objects=objects, shapes=tuple(args["shapes"]))
    env, cam = cell.config.envelope, cell.camera
    background = cell.background_image() if args["protocol"] == "appendix_a" else None
    images, depths, centres_m, centres_px, yaws = [], [], [], [], []
    actions_m, executed = [], []

    def observe():
        frame = cell.render(depth=args["depth"] or background is not None, segmentation=False)
        states = cell.object_states()
        images.append(frame.rgb)
        depths.append(frame.depth)
        centres_m.append([s.xy for s in states])
        centres_px.append([s.pixel for s in states])
        yaws.append([s.yaw for s in states])
        return frame

    frame = observe()
    for _ in range(args["steps"]):
        push = None
        if background is not None:
            mask = foreground_mask(frame.rgb, background)
            push = appendix_a_push(mask, frame.depth, cam, env, rng)
        if push is None:  # synthetic protocol (or nothing visible for appendix A)
            push = random_push(np.array(centres_m[-1]), env, rng, cell.occupied)
        outcome = cell.push(*push)
        actions_m.append(np.array(push))
        executed.append(outcome.executed)
        frame = observe()
    actions_m = np.array(actions_m)
    flat = np.column_stack(
        [actions_m.reshape(-1, 2), np.full(actions_m.size // 2, cell.config.table_z)]
    )
    actions_px = cam.project(flat).reshape(actions_m.shape)
    video_data = {
        "images": np.stack(images),
        "actions_m": actions_m,
        "actions_px": actions_px,
        "executed": np.array(executed),
        "centres_m": np.array(centres_m),
        "centres_px": np.array(centres_px),
        "yaw": np.array(yaws),
        "ids": np.arange(objects),
        "n_objects": objects,
        "video_index": video,
        "seed": scene_seed,
        "objects_json": json.dumps([asdict(o) for o in cell.objects]),
    }
    if args["depth"]:
        video_data["depth"] = np.stack(depths)
    return video_data


def _init_worker(width: int, height: int) -> None:
    global _cell
    os.environ.setdefault("MUJOCO_GL", "egl")
    _cell = PushCell(CellConfig(image_width=width, image_height=height))


def _shard_videos(shard: int, args: dict) -> tuple[list[dict], dict]:
    """Shard `shard`'s videos and its file attributes, from this process's cell."""
    first = shard * args["videos_per_shard"]
    videos = range(first, min(first + args["videos_per_shard"], args["videos"]))
    data = [collect_video(_cell, v, args) for v in videos]
    cam = _cell.camera
    cfg = _cell.config
    attrs = {
        "camera_K": cam.K,
        "T_base_camera": cam.T_base_camera,
        "image_width": cam.width,
        "image_height": cam.height,
        "table_z": cfg.table_z,
        "envelope": json.dumps(asdict(cfg.envelope)),
        "protocol": args["protocol"],
    }
    return data, attrs


def _collect_shard(job: tuple[int, str, dict]) -> tuple[int, int]:
    """A local worker writes its shard itself (the same folder as the driver's)."""
    shard, out, args = job
    data, attrs = _shard_videos(shard, args)
    write_shard(shard_path(out, shard), data, attrs, with_depth=args["depth"])
    return shard, len(data)


def shard_task(shard: int, args: dict) -> tuple[list[dict], dict]:
    """A Ray task: the shard's videos, returned to the driver, which alone writes shards (a
    worker killed mid-shard leaves nothing behind; its retry is written once)."""
    if _cell is None or [_cell.camera.width, _cell.camera.height] != list(args["size"]):
        _init_worker(*args["size"])
    return _shard_videos(shard, args)


def _shards_on_ray(address: str, out: Path, todo: list[int], args: dict):
    """(shard, videos written) as the cluster's tasks finish; a shard whose task failed every
    try is reported and left for a rerun (the same command resumes it)."""
    from ocmpc_core.ray_tasks import Resources, connected, run_tasks

    with connected(address) as ray:
        for shard, result, why in run_tasks(ray, shard_task, todo, lambda s: (s, args),
                                            lambda s: Resources(cpus=1)):
            if result is None:
                print(f"collect: shard {shard} failed on the cluster, left for a rerun: {why}",
                      file=sys.stderr)
                yield shard, 0
                continue
            data, attrs = result
            write_shard(shard_path(out, shard), data, attrs, with_depth=args["depth"])
            yield shard, len(data)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out", required=True, help="collection folder (created; resumed if it exists)"
    )
    ap.add_argument("--videos", type=int, default=1000, help="videos (default 1000; paper: 10k)")
    ap.add_argument(
        "--steps", type=int, default=30, help="pushes per video (default 30; paper: 60)"
    )
    ap.add_argument(
        "--objects", default="1,2", help="object counts, cycled over videos (default 1,2)"
    )
    ap.add_argument(
        "--shapes", default="l", help=f"comma-separated shapes from {','.join(SHAPES)} (default l)"
    )
    ap.add_argument(
        "--protocol",
        choices=("synthetic", "appendix_a"),
        default="synthetic",
        help="synthetic: pushes through random objects (paper's sim); appendix_a: the real "
        "cell's background-subtraction procedure",
    )
    ap.add_argument(
        "--size", type=int, nargs=2, default=(128, 128), metavar=("W", "H"), help="image size"
    )
    ap.add_argument("--depth", action="store_true", help="also store depth (float16 metres)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--videos-per-shard", type=int, default=25)
    ap.add_argument(
        "--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
        help="collect each shard as a Ray task (a new local instance, or the cluster at ADDRESS); "
        "the tasks return videos and this process writes the shards (docs/cluster.md)")
    a = ap.parse_args(argv)
    try:
        objects = [int(v) for v in a.objects.split(",")]
        shapes = [s.strip() for s in a.shapes.split(",") if s.strip()]
        if any(not 1 <= n <= 4 for n in objects):
            raise ValueError(f"--objects must be in 1..4, got {a.objects}")
        if not shapes or any(s not in SHAPES for s in shapes):
            raise ValueError(f"--shapes must be from {','.join(SHAPES)}, got {a.shapes}")
        if min(a.videos, a.steps, a.workers, a.videos_per_shard) < 1:
            raise ValueError("--videos, --steps, --workers and --videos-per-shard must be >= 1")
    except ValueError as exc:
        print(f"collect: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    args = {
        "videos": a.videos,
        "steps": a.steps,
        "objects": objects,
        "shapes": shapes,
        "protocol": a.protocol,
        "size": list(a.size),
        "depth": a.depth,
        "seed": a.seed,
        "videos_per_shard": a.videos_per_shard,
        "schema_version": 1,
    }
    try:
        write_meta(out, args)
    except DatasetError as exc:
        print(f"collect: {exc}", file=sys.stderr)
        return 2
    for partial in out.glob("*.partial"):
        partial.unlink()  # an interrupted shard: redone from scratch below
    n_shards = -(-a.videos // a.videos_per_shard)
    done = complete_shards(out)
    todo = [s for s in range(n_shards) if s not in done]
    done_videos = sum(
        min(a.videos_per_shard, a.videos - s * a.videos_per_shard) for s in done if s < n_shards
    )
    from tqdm import tqdm

    bar = tqdm(total=a.videos, initial=done_videos, unit="video", desc="collect", file=sys.stderr)
    t0 = time.perf_counter()
    new_videos = 0
    if todo and a.ray is not None:
        from ocmpc_core.ray_tasks import ClusterError

        try:
            for _, n in _shards_on_ray(a.ray, out, todo, args):
                new_videos += n
                bar.update(n)
        except ClusterError as exc:
            print(f"collect: {exc}", file=sys.stderr)
            return 2
    elif todo:
        ctx = mp.get_context("spawn")
        with ctx.Pool(
            min(a.workers, len(todo)), initializer=_init_worker, initargs=tuple(a.size)
        ) as pool:
            for _, n in pool.imap_unordered(_collect_shard, [(s, str(out), args) for s in todo]):
                new_videos += n
                bar.update(n)
    bar.close()
    missing = n_shards - len(complete_shards(out))
    elapsed = time.perf_counter() - t0
    pushes = new_videos * a.steps
    rate = f", {pushes / elapsed:.0f} pushes/s" if pushes else ""
    print(
        f"collect: {out}: {n_shards} shards, {a.videos} videos x {a.steps} pushes "
        f"({new_videos} new videos in {elapsed:.1f} s{rate})"
        + (f"; {missing} shard(s) failed: run the same command again" if missing else "")
    )
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
