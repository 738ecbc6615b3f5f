"""`ros2 run ocmpc_bringup record_pushes`: random pushes on the simulated cell, recorded through
the graph into dataset shards (the real cell's collection procedure, with the sim standing in).

Starts `recording_graph` (sim_bridge with the arm, push_executor, segmentation, push_recorder,
random_pusher) as processes in an isolated ROS domain, shows progress by the shards written, and
stops the graph when the pusher has finished and its last video is written. Interrupted, the same
command resumes: the recorder goes on after the last complete video (the pusher's seed moves on
with it, so no scene is recorded twice).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ocmpc_core.push_dataset import complete_shards

from .demo_graph import recording_graph
from .process_graph import ProcessGraph, isolated_ros_env


def record(out: Path, videos: int, per_video: int, seed: int, n_objects: int, robot: str,
           camera: dict, timeout_s: float, domain_id: int | None = None) -> dict:
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    done_before = len(complete_shards(out))
    todo = videos - done_before
    if todo <= 0:
        return {"videos": done_before, "new_videos": 0, "pushes_per_minute": None}
    env = isolated_ros_env(domain_id)
    print(f"record_pushes: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {out}/logs", flush=True)
    # a resumed run starts from another scene seed: the bridge's resets count up from `seed`
    scene_seed = seed + done_before + 1
    specs = recording_graph(str(out), todo * per_video, per_video, scene_seed, n_objects,
                            camera, robot)
    bar = tqdm(total=videos, initial=done_before, unit="video", desc="record", file=sys.stderr)
    t0 = time.monotonic()
    with ProcessGraph(out / "logs", env) as graph:
        graph.start_all(specs)
        deadline, pusher_done_at = t0 + timeout_s, None
        while time.monotonic() < deadline:
            n = len(complete_shards(out))
            bar.update(n - bar.n)
            if n >= videos:
                break
            pusher = graph.procs["random_pusher"].poll()
            if pusher is not None:  # its last push is answered; the last video follows
                pusher_done_at = pusher_done_at or time.monotonic()
                if pusher != 0 or time.monotonic() > pusher_done_at + 30.0:
                    break
            for name, proc in graph.procs.items():
                if name != "random_pusher" and proc.poll() is not None:
                    raise RuntimeError(f"{name} exited ({proc.returncode}); log tail:\n"
                                       f"{graph.log(name)[-2000:]}")
            time.sleep(1.0)
    bar.close()
    minutes = (time.monotonic() - t0) / 60
    new = len(complete_shards(out)) - done_before
    return {"videos": done_before + new, "new_videos": new, "minutes": minutes,
            "pushes_per_minute": new * per_video / minutes if minutes else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="dataset folder (created; resumed if it exists)")
    ap.add_argument("--videos", type=int, default=30, help="videos in the folder (default 30)")
    ap.add_argument("--pushes-per-video", type=int, default=10, help="pushes per video (10)")
    ap.add_argument("--seed", type=int, default=0, help="scene and push seed (default 0)")
    ap.add_argument("--n-objects", type=int, default=2, help="objects on the table (default 2)")
    ap.add_argument("--robot", choices=("sawyer", "finger"), default="sawyer",
                    help="sawyer (default): the arm behind push_executor; finger: fast stand-in")
    ap.add_argument("--camera", default=None,
                    help="sim camera preset (default: the bridge's, Kinect V2 qhd)")
    ap.add_argument("--noise", choices=("none", "kinect2"), default=None, help="sensor noise")
    ap.add_argument("--timeout", type=float, default=4 * 3600.0, help="seconds (default 4 h)")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS domain (default: a free one in 1..101; ocmpc graphs on one "
                    "machine claim theirs with a lock file, other ROS graphs are not seen)")
    a = ap.parse_args(argv)
    if min(a.videos, a.pushes_per_video) < 1 or not 1 <= a.n_objects <= 4:
        print("record_pushes: --videos, --pushes-per-video >= 1 and --n-objects in 1..4",
              file=sys.stderr)
        return 2
    camera = {k: v for k, v in (("camera", a.camera), ("noise", a.noise)) if v is not None}
    try:
        result = record(Path(a.out).resolve(), a.videos, a.pushes_per_video, a.seed, a.n_objects,
                        a.robot, camera, a.timeout, a.domain_id)
    except RuntimeError as exc:
        print(f"record_pushes: {exc}", file=sys.stderr)
        return 1
    rate = result["pushes_per_minute"]
    print(f"record_pushes: {a.out}: {result['videos']} videos x {a.pushes_per_video} pushes "
          f"({result['new_videos']} new" + (f", {rate:.1f} pushes/min)" if rate else ")"))
    return 0 if result["videos"] >= a.videos else 1


if __name__ == "__main__":
    sys.exit(main())
