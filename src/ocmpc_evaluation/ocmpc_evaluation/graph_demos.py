"""`ros2 run ocmpc_evaluation graph_demos`: the demo episode through the whole graph, over seeds
and camera sizes, judged by ground truth.

Each run is `ros2 run ocmpc_bringup demo` (five node processes over DDS, an isolated domain): the
Kinect V2 qhd camera with sensor noise for each of --seeds, then --size-seed at each of --sizes.
One line per run: success (every object within 2 cm of its goal by ground truth), the per-object
final distances, pushes, the planner's own state, camera frame -> push median and p90 (and, of
that, the planning median). With --doc
the lines go into that page (`make bench-demo` writes docs/results_camera.md). Runs through DDS
are not bit-for-bit repeatable: each line is one run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ocmpc_bringup.demo import run_episode

from .measurement_doc import MeasurementLog

# --sizes names: a camera preset, or WxH (the qhd preset's camera at another image size)
PRESET_SIZES = ("kinect2_qhd", "kinect2_hd", "kinect2_sd", "model")


def camera_setting(name: str) -> dict[str, object]:
    """A --sizes entry -> the bridge's camera parameters (noise stays the default, kinect2)."""
    if name in PRESET_SIZES:
        return {"camera": name}
    try:
        width, height = (int(v) for v in name.lower().split("x"))
    except ValueError:
        raise SystemExit(f"graph_demos: size '{name}' is neither a preset "
                         f"({', '.join(PRESET_SIZES)}) nor WxH") from None
    return {"camera": "kinect2_qhd", "image_width": width, "image_height": height}


def describe(label: str, seed: int, summary: dict) -> str:
    final = summary.get("final_distance_per_object_m") or []
    latency = summary.get("image_to_push_ms") or []
    plan = [v for v in summary.get("plan_ms") or [] if np.isfinite(v)]
    timing = "no pushes"
    if latency:
        median, p90 = np.median(latency), np.percentile(latency, 90)
        timing = f"frame->push median {median:.1f} ms, p90 {p90:.1f}"
        timing += f" (planning median {np.median(plan):.1f})" if plan else ""
    verdict = "SUCCESS" if summary.get("success") else "miss"
    answered = ", ".join(f"{summary.get('pushes_' + k, 0)} {k.replace('_', ' ')}"
                         for k in ("executed", "not_executed", "rejected", "unanswered")
                         if k == "executed" or summary.get("pushes_" + k))
    return (f"{label:>12} seed {seed}: {verdict:7} final per object "
            f"{[round(d, 3) for d in final]} m after {summary.get('steps')} pushes "
            f"({answered}; planner: {summary.get('planner_state')}); {timing}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3", help="scene seeds at the default camera")
    ap.add_argument("--sizes", default="kinect2_hd,kinect2_sd,640x480",
                    help="other camera sizes: presets or WxH (comma-separated; '' for none)")
    ap.add_argument("--size-seed", type=int, default=0, help="the scene seed for --sizes")
    ap.add_argument("--max-steps", type=int, default=40)
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per run")
    ap.add_argument("--out", default="out/graph_demos")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    ap.add_argument("--robot", choices=("finger", "sawyer"), default="finger",
                    help="who pushes: the bridge's finger (default here: the latency runs of "
                    "docs/results_camera.md, 7 runs in ~5 min) or the simulated arm (~3 min a "
                    "run)")
    a = ap.parse_args(argv)
    runs = [("kinect2_qhd", int(s), {}) for s in a.seeds.split(",") if s.strip()]
    runs += [(n, a.size_seed, camera_setting(n)) for n in a.sizes.split(",") if n.strip()]
    arm = a.robot == "sawyer"
    log = MeasurementLog("graph_demos", "The demo through the whole graph, judged by ground truth"
                         + (", the simulated Sawyer executing every push behind push_executor"
                            if arm else "") + " (`make bench-demo`)", argv,
                         section="graph_demos_sawyer" if arm else None)
    successes = 0
    for label, seed, camera in runs:
        out = Path(a.out) / f"{label}_seed{seed}"
        run_episode(out.resolve(), seed, 0.15, a.max_steps, a.timeout, None, camera, a.robot)
        summary = json.loads((out / "summary.json").read_text())
        successes += bool(summary.get("success"))
        log.print(describe(label, seed, summary))
    log.print(f"{successes} of {len(runs)} runs reached the goal (2 cm, ground truth)")
    log.write(a.doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
