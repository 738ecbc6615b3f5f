"""`ros2 run ocmpc_sim_bridge bench_cem`: time of one CEM planning step at the paper's settings.

S=200 samples, K=10 elites, tau=3 iterations, H=5 pushes, through the shipped forward model, from real
frames of the simulated cell; median and p90 over --repeats plans, for 1 and 2 objects, on the CPU
(and on CUDA when torch sees a GPU).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/forward_in")
    ap.add_argument("--repeats", type=int, default=30)
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch
    from ocmpc_planner.forward_model import ForwardModel
    from ocmpc_planner.mpc import ObjectCentricMPC

    from .push_cell import PushCell

    cell = PushCell()
    print(f"CEM step, S=200 K=10 tau=3 H=5: {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads)")
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    for device in devices:
        model = ForwardModel.load(a.model, device="cpu")
        for n in (1, 2):
            states = cell.reset(1, n_objects=n)
            goal = cell.goal_poses(np.random.default_rng(0), 0.1)
            goal_px = cell.camera.project(np.column_stack([goal[:, :2], [o.height for o in cell.objects]]))
            mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None, seed=0)
            mpc.start(cell.render().rgb, np.array([s.pixel for s in states]), cell.goal_image(goal), goal_px)
            times = []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                mpc.plan()
                times.append(1000 * (time.perf_counter() - t0))
            print(f"  {device} {n} object(s): median {np.median(times):.1f} ms, p90 {np.percentile(times, 90):.1f} ms")
    cell.close()


if __name__ == "__main__":
    main()
