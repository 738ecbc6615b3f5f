"""`ros2 run ocmpc_evaluation bench_cem`: time of one CEM planning step at the paper's settings.

S=200 samples, K=10 elites, tau=3 iterations, H=5 pushes, through the shipped forward model, from
real frames of the simulated cell, for 1-4 objects. Four rollout paths in the same run, their plans
interleaved (the machine's load hits them alike): `ForwardModel.predict` per sample in a Python
loop, `ForwardModel.predict` batched (eager, the model as trained), the rearranged rollout
(`fast_rollout.RolloutCost`) eager and compiled. Each path plans from a new estimate (its state is
encoded, as in the closed loop after each push) and then replans it (the encoding is reused: the
search alone). The paths' plans are compared push by push.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from .measurement_doc import MeasurementLog, interleaved_medians_ms

PATHS = {  # name -> MPCConfig overrides
    "eager": {"rollout": "eager"},
    "fast": {"rollout": "fast"},
    "compiled": {"rollout": "fast", "compile": True},
}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/forward_in")
    ap.add_argument("--repeats", type=int, default=40, help="plans per path (default 40)")
    ap.add_argument(
        "--loop-repeats", type=int, default=2, help="plans of the per-sample loop (default 2)"
    )
    ap.add_argument("--objects", default="1,2,3,4", help="object counts (default 1,2,3,4)")
    ap.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    log = MeasurementLog(
        "bench_cem", "Planning: one CEM step at the paper's settings (`make bench-cem`)", argv
    )
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from ocmpc_models.forward_model import ForwardModel
    from ocmpc_planner.mpc import MPCConfig, ObjectCentricMPC
    from ocmpc_sim_bridge.push_cell import PushCell

    cell = PushCell()
    model = ForwardModel.load(a.model, device=a.device)
    log.print(
        f"CEM step, S=200 K=10 tau=3 H=5 on {a.device}: {os.cpu_count()} cores, torch "
        f"{torch.__version__} ({torch.get_num_threads()} threads); median (p90) ms per plan "
        f"over {a.repeats} plans per path, {a.loop_repeats} for the loop"
    )
    for n in (int(x) for x in a.objects.split(",")):
        states = cell.reset(1, n_objects=n)
        goal = cell.goal_poses(np.random.default_rng(0), 0.1)
        goal_px = cell.camera.project(
            np.column_stack([goal[:, :2], [o.height for o in cell.objects]])
        )
        rgb, goal_rgb = cell.render().rgb, cell.goal_image(goal)
        b = np.array([s.pixel for s in states])

        # the plans repeat from one scene (a stall): stall_steps 0 keeps the paper's search,
        # stall_steps 1 times the wider one the planner switches to on a stall
        def planner(stall_steps: int = 0, **overrides) -> ObjectCentricMPC:
            mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None,
                                   MPCConfig(stall_steps=stall_steps, **overrides), seed=0,
                                   device=a.device)
            mpc.start(rgb, b, goal_rgb, goal_px)
            return mpc

        def timed(mpc: ObjectCentricMPC, r: int, batched: bool = True) -> tuple[float, np.ndarray]:
            """A plan from estimate r: r and r - 1 differ (a new frame: the state is encoded),
            r == r - 1 repeats one (a replan of the same observation: the encoding is reused)."""
            mpc.set_observation(rgb, b + 1e-3 * (r % 2))
            t0 = time.perf_counter()
            push = mpc.plan(batched=batched)[0]
            return 1000 * (time.perf_counter() - t0), push

        mpcs = {name: planner(**over) for name, over in PATHS.items()}
        t0 = time.perf_counter()
        timed(mpcs["compiled"], 0)
        first_s = time.perf_counter() - t0
        for name in ("eager", "fast"):
            timed(mpcs[name], 0)
        new: dict[str, list[float]] = {name: [] for name in PATHS}
        same: dict[str, list[float]] = {name: [] for name in PATHS}
        pushes: dict[str, list[np.ndarray]] = {name: [] for name in PATHS}
        for r in range(1, a.repeats + 1):
            for name, mpc in mpcs.items():
                for store, estimate in ((new, r), (same, r)):  # a new frame, then a replan
                    ms, push = timed(mpc, estimate)
                    store[name].append(ms)
                    pushes[name].append(push)
        loop_mpc = planner()
        loop = [timed(loop_mpc, r, batched=False)[0] for r in range(a.loop_repeats)]
        wide_mpc = planner(stall_steps=1, compile=True)
        wide = [timed(wide_mpc, r)[0] for r in range(a.repeats + 1)][1:]  # 1st: not a stall yet
        diff_mm = {
            name: 1000 * float(np.abs(np.array(pushes[name]) - np.array(pushes["eager"])).max())
            for name in ("fast", "compiled")
        }
        w = wide_mpc.config.stall_cem
        compiled = mpcs["compiled"].fast_cost.is_compiled

        def row(times: dict[str, list[float]]) -> str:
            med = {k: float(np.median(t)) for k, t in times.items()}
            p90 = {k: float(np.percentile(t, 90)) for k, t in times.items()}
            return "; ".join(
                f"{k} {med[k]:.1f} ({p90[k]:.1f})"
                + ("" if k == "eager" else f" x{med['eager'] / med[k]:.2f}")
                for k in PATHS
            ) + f"; x{np.median(loop) / med['compiled']:.0f} vs the loop"

        encode_ms = _encode_times(model, rgb, b, a.device, a.repeats)
        gflop = _plan_gflop(mpcs["fast"])
        gemm = _gemm_gflops(200 * n, model.config.hidden, 4 * model.config.hidden, a.device)
        log.print(
            f"  {n} object(s), state encoding (crops + encoder): as trained "
            f"{encode_ms['trained']:.2f} ms; folded BN + channels-last, oneDNN "
            f"{encode_ms['folded']:.2f} ms x{encode_ms['trained'] / encode_ms['folded']:.2f}; "
            f"and native convolutions (what the planner runs) {encode_ms['planning']:.2f} ms "
            f"x{encode_ms['trained'] / encode_ms['planning']:.2f}"
        )
        log.print(
            f"  {n} object(s), replan of one observation: {row(same)}\n"
            f"  {n} object(s), plan from a new frame (state encoded): {row(new)}\n"
            f"    per-sample loop {np.median(loop):.0f} ms; "
            f"{'compiled' if compiled else 'compile FELL BACK TO EAGER'}, first compiled plan "
            f"{first_s:.1f} s; pushes vs eager: max {diff_mm['fast']:.4f} mm (fast), "
            f"{diff_mm['compiled']:.4f} mm (compiled); wider search on a stall (S={w.samples}, "
            f"tau={w.iterations}, compiled, new frames) {np.median(wide):.1f}\n"
            f"    a replan is {gflop:.2f} GFLOP of matrix products (counted on the fast path): "
            f"{1000 * gflop / np.median(same['compiled']):.0f} GFLOP/s compiled; this CPU's own "
            f"GEMM of the rollout's largest shape ({200 * n}x{model.config.hidden} @ "
            f"{model.config.hidden}x{4 * model.config.hidden}) runs at {gemm:.0f} GFLOP/s"
        )
    cell.close()
    log.write(a.doc)


def _plan_gflop(mpc) -> float:
    """GFLOP of one replan (the search alone: the encoding is reused), as torch counts them."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        mpc.plan()
    return counter.get_total_flops() / 1e9


def _gemm_gflops(m: int, k: int, n: int, device: str, repeats: int = 50) -> float:
    """GFLOP/s of this machine's (m, k) @ (k, n) float32 GEMM: what the rollout's matrix products
    could reach at best."""
    import torch

    x, w = torch.randn(m, k, device=device), torch.randn(k, n, device=device)
    times = []
    for r in range(repeats + 5):
        t0 = time.perf_counter()
        torch.mm(x, w)
        if device != "cpu":
            torch.cuda.synchronize()
        if r >= 5:
            times.append(time.perf_counter() - t0)
    return 2 * m * k * n / float(np.median(times)) / 1e9


def _encode_times(model, rgb, b, device: str, repeats: int) -> dict[str, float]:
    """Median ms of one state encoding with the model as trained, with its BatchNorms folded
    (every convolution through oneDNN), and as the planner runs it (`ForwardModel.for_planning`:
    folded, a few crops convolved without oneDNN), interleaved."""
    import copy

    import torch

    from ocmpc_core.image_tensor import rgb_to_tensor

    planning = model.for_planning()
    onednn_only = copy.deepcopy(planning)
    onednn_only.encoder.native_conv_max_batch = 0
    encoders = {"trained": model.eval(), "folded": onednn_only, "planning": planning}
    centres = torch.from_numpy(b).float()[None].to(device)
    mask = torch.ones(1, len(b), dtype=torch.bool, device=device)
    with torch.no_grad():
        return interleaved_medians_ms(
            {name: (lambda m=m: m.encode(rgb_to_tensor(rgb, device), centres, mask))
             for name, m in encoders.items()}, 5 * repeats)

if __name__ == "__main__":
    main()
