"""`ros2 run ocmpc_evaluation bench_ray`: what running the benchmark's episodes as Ray tasks
costs against local worker processes, on the same episodes in one run.

Measures Ray's start-up (a new local instance, or joining `--address`), then the same jobs
through `benchmark.run` with `--workers N` processes and as Ray tasks (their first episodes
include each worker's start: imports, cell, weights), and checks the two give identical
episodes.
"""

from __future__ import annotations

import argparse
import time

from .measurement_doc import MeasurementLog


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="two_objects")
    ap.add_argument("--method", default="ocmpc")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--steps", type=int, default=40, help="push budget per episode (default 40)")
    ap.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    ap.add_argument("--address", default=None, help="a running cluster (default: a new local "
                    "instance with --workers CPUs)")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    log = MeasurementLog("bench_ray", "Episodes as Ray tasks against local worker processes "
                         "(`make bench-ray`)", argv)
    from ocmpc_core.ray_tasks import connected

    from . import benchmark
    from .methods import ModelBank

    # compiling is per process and the same for both paths: left out, so episodes are compared
    config = benchmark.BenchmarkConfig(steps=a.steps, compile=False)
    jobs = [benchmark.Job(a.scenario, a.method, 1000 + i) for i in range(a.episodes)]
    digests = ModelBank(config).digests([a.method])
    log.print(f"{a.episodes} episodes of {a.scenario} / {a.method}, up to {a.steps} pushes, "
              "no torch.compile")

    t0 = time.perf_counter()
    local = {f.job: f.record for f in benchmark.run(jobs, config, a.workers, progress=False)}
    t_local = time.perf_counter() - t0
    log.print(f"  --workers {a.workers}: {t_local:6.1f} s, {t_local / a.episodes:5.2f} s/episode "
              "(incl. starting the processes)")

    t0 = time.perf_counter()
    with connected(a.address, None if a.address else a.workers) as ray:
        t_start = time.perf_counter() - t0
        cpus = ray.cluster_resources().get("CPU", 0)
        t0 = time.perf_counter()
        on_ray = {f.job: f.record for f in benchmark.run(
            jobs, config, 1, progress=False, ray_address=a.address or "local", digests=digests)}
        t_ray = time.perf_counter() - t0
    log.print(f"  Ray start-up ({a.address or 'new local instance'}, {cpus:.0f} CPUs): "
              f"{t_start:5.1f} s")
    log.print(f"  --ray:       {t_ray:6.1f} s, {t_ray / a.episodes:5.2f} s/episode "
              f"(incl. starting the workers); throughput x{t_local / t_ray:.2f} of --workers "
              f"{a.workers}, x{t_local / (t_ray + t_start):.2f} counting Ray's start-up")
    same = sum(local[j] is not None and on_ray.get(j) is not None
               and local[j].outcome() == on_ray[j].outcome() for j in jobs)
    log.print(f"  episodes with identical pushes and distances: {same} of {len(jobs)}")
    log.write(a.doc)


if __name__ == "__main__":
    main()
