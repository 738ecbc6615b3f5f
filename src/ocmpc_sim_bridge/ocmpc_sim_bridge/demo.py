"""`ros2 run ocmpc_sim_bridge demo`: the simulated cell end to end, as separate ROS 2 processes.

Starts the sim bridge and the scripted pusher in an isolated ROS domain, waits for the episode to
finish, reaps every process and leaves `episode.gif`, `summary.json` and the node logs in --out.
(Until the planner exists the pusher is scripted; the same harness will run the full graph.)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .process_graph import ProcessGraph, isolated_ros_env


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    ap.add_argument("--pushes", type=int, default=6, help="pushes to execute (default: 6)")
    ap.add_argument("--seed", type=int, default=0, help="scene seed (default: 0)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds before giving up (default: 120)")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = isolated_ros_env()
    print(f"demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {out / 'logs'}", flush=True)
    with ProcessGraph(out / "logs", env) as graph:
        graph.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=["-p", f"seed:={args.seed}"])
        graph.start("scripted_pusher", "ocmpc_sim_bridge", "scripted_pusher",
                    ros_args=["-p", f"out_dir:={out}", "-p", f"n_pushes:={args.pushes}"])
        try:
            code = graph.wait("scripted_pusher", args.timeout)
        except TimeoutError as exc:
            print(f"demo: {exc}", file=sys.stderr)
            return 1
    if code != 0 or not (out / "summary.json").exists():
        print(f"demo: scripted_pusher exited with {code}; see {out / 'logs'}", file=sys.stderr)
        return 1
    summary = json.loads((out / "summary.json").read_text())
    for i, rec in enumerate(summary["pushes"], 1):
        moved = [((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
                 for a, b in zip(rec["poses_after"], rec["poses_before"])]
        print(f"push {i}: object {rec['object']} {rec['status']}, object displacement (m): "
              + ", ".join(f"{m:.3f}" for m in moved))
    print(f"demo: wrote {out / 'episode.gif'} and {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
