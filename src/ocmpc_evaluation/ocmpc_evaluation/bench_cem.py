"""`ros2 run ocmpc_evaluation bench_cem`: time of one CEM planning step at the paper's settings.

S=200 samples, K=10 elites, tau=3 iterations, H=5 pushes, through the shipped forward model, from
real frames of the simulated cell; median and p90 over --repeats plans, for 1 and 2 objects,
against the same plan with each sample rolled out in a plain Python loop (same model, same run).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from .measurement_doc import MeasurementLog


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/forward_in")
    ap.add_argument("--repeats", type=int, default=50, help="plans per measurement (default 50)")
    ap.add_argument(
        "--loop-repeats",
        type=int,
        default=3,
        help="plans of the per-sample loop baseline (default 3)",
    )
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    log = MeasurementLog(
        "bench_cem", "Planning: one CEM step at the paper's settings (`make bench-cem`)", argv
    )
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from ocmpc_planner.forward_model import ForwardModel
    from ocmpc_planner.mpc import MPCConfig, ObjectCentricMPC
    from ocmpc_sim_bridge.push_cell import PushCell

    cell = PushCell()
    log.print(
        f"CEM step, S=200 K=10 tau=3 H=5: {os.cpu_count()} cores, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads)"
    )
    for device in ["cpu"]:
        model = ForwardModel.load(a.model, device=device)
        for n in (1, 2):
            states = cell.reset(1, n_objects=n)
            goal = cell.goal_poses(np.random.default_rng(0), 0.1)
            goal_px = cell.camera.project(
                np.column_stack([goal[:, :2], [o.height for o in cell.objects]])
            )
            # the plans repeat from one state (a stall): stall_steps 0 keeps the paper's search,
            # stall_steps 1 times the wider one the planner switches to on a stall
            def planner(stall_steps: int) -> ObjectCentricMPC:
                mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None,
                                       MPCConfig(stall_steps=stall_steps), seed=0)
                mpc.start(cell.render().rgb, np.array([s.pixel for s in states]),
                          cell.goal_image(goal), goal_px)
                return mpc

            def timed(mpc: ObjectCentricMPC, batched: bool, repeats: int) -> list[float]:
                out = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    mpc.plan(batched=batched)
                    out.append(1000 * (time.perf_counter() - t0))
                return out

            paper = planner(0)
            times, loop = timed(paper, True, a.repeats), timed(paper, False, a.loop_repeats)
            wide_mpc = planner(1)
            wide = timed(wide_mpc, True, a.repeats)[1:]  # the first plan is not a stall yet
            w = wide_mpc.config.stall_cem
            log.print(
                f"  {device} {n} object(s): batched median {np.median(times):.1f} ms (p90 "
                f"{np.percentile(times, 90):.1f}) over {a.repeats}; per-sample loop median "
                f"{np.median(loop):.0f} ms "
                f"over {a.loop_repeats} -> x{np.median(loop) / np.median(times):.0f}; "
                f"wider search after a stall (S={w.samples}, tau={w.iterations}) median "
                f"{np.median(wide):.1f} ms -> x{np.median(wide) / np.median(times):.1f}"
            )
    cell.close()
    log.write(a.doc)


if __name__ == "__main__":
    main()
