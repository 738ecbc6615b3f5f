"""`ros2 run ocmpc_evaluation bench_ik`: is every push the planner may send reachable by the
Sawyer, and how long does its IK take?

Random pushes inside the push envelope (start uniform on the table, a direction and a length up to
the envelope's longest, the end inside), each solved as the push executor will: the finger-tip path
of `push_path.tip_path` (above the start, down, the stroke in 1 cm steps, up), every waypoint's IK
seeded with the previous one, the first from the nominal pose. Reports reachable pushes and the
time of each IK solve.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .measurement_doc import MeasurementLog


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pushes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    from ocmpc_core.push_envelope import PushEnvelope
    from ocmpc_sawyer.finger_ik import FingerIK
    from ocmpc_sawyer.push_path import PushPathConfig, Unreachable, solve_path, tip_path

    log = MeasurementLog("bench_ik", "Sawyer finger-tip IK over the push envelope "
                         "(`make bench-ik`)", argv)
    env, path_config, ik = PushEnvelope(), PushPathConfig(), FingerIK()
    rng = np.random.default_rng(a.seed)
    solves: list[float] = []  # ms, every IK solve
    solve = ik.solve

    def timed_solve(*args):
        t0 = time.perf_counter()
        result = solve(*args)
        solves.append(1000 * (time.perf_counter() - t0))
        return result

    ik.solve = timed_solve
    reached, failures, waypoints = 0, [], 0
    for _ in range(a.pushes):
        while True:  # a push the envelope accepts
            start = rng.uniform([env.x_min, env.y_min], [env.x_max, env.y_max])
            angle, length = rng.uniform(-np.pi, np.pi), rng.uniform(0.005, env.max_length_m)
            end = start + length * np.array([np.cos(angle), np.sin(angle)])
            if env.x_min <= end[0] <= env.x_max and env.y_min <= end[1] <= env.y_max:
                break
        path = tip_path(start, end, 0.0, path_config)
        waypoints += len(path)
        try:
            solve_path(ik, path)
            reached += 1
        except Unreachable as exc:
            failures.append(str(exc))
    t = np.array(solves)
    log.print(f"{a.pushes} random pushes in the envelope x [{env.x_min}, {env.x_max}] y "
              f"[{env.y_min}, {env.y_max}] m, up to {env.max_length_m} m long, "
              f"{waypoints / a.pushes:.1f} waypoints each (tolerance "
              f"{ik.config.tolerance_m * 1000:.0f} mm, {np.degrees(ik.config.tolerance_rad):.1f} "
              "deg)")
    log.print(f"  reachable: {reached} of {a.pushes} ({100 * reached / a.pushes:.1f} %)")
    log.print(f"  IK solve ({len(t)} waypoints): median {np.median(t):.2f} ms, p90 "
              f"{np.percentile(t, 90):.2f}, p99 {np.percentile(t, 99):.2f}, max {t.max():.2f}")
    for f in failures[:5]:
        log.print(f"  unreachable: {f}")
    log.write(a.doc)


if __name__ == "__main__":
    main()
