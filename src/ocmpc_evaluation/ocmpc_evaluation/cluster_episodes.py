"""`benchmark --ray`: each episode one Ray task (`ocmpc_core.ray_tasks`) running the same episode
function as the benchmark's local workers (handed in by `benchmark.run`), so an episode's result
does not depend on where it ran.

Weights travel once per worker, not once per episode: the driver puts the bytes of every weights
file the methods plan with into Ray's object store once; a worker fetches them on its first
episode, checks each file's sha256 against the driver's digests (the episode log's), writes them
to a folder named by those digests and builds its cell and models from there, then reuses them
for every later episode of the run. Workers need the workspace installed (the packages), not the
weights.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

from ocmpc_core.ray_tasks import Resources, connected, run_tasks

from .methods import METHODS, WEIGHTS, ModelBank

_WORKER_RUN: dict = {}  # this worker's run: the object id its weights came from


def weights_payload(config, methods: list[str]) -> dict[str, dict[str, bytes]]:
    """{weights name: {file name: bytes}} for every weights file the methods plan with."""
    from ocmpc_models.weights_file import weights_paths

    bank = ModelBank(config)
    names = sorted({n for m in methods for n in METHODS[m].weights})
    return {n: {p.name: p.read_bytes() for p in weights_paths(bank.stem(n))} for n in names}


def _digest(files: dict[str, bytes]) -> str:
    """The episode log's digest of one weights entry: its safetensors file's sha256 prefix."""
    tensors = next(b for name, b in files.items() if name.endswith(".safetensors"))
    return hashlib.sha256(tensors).hexdigest()[:16]


def _prepare_worker(config, boxed_ref: list, digests: dict[str, str],
                    init_worker: Callable) -> None:
    """This worker's cell, config and models for the run whose weights are `boxed_ref[0]`
    (boxed so that Ray hands over the reference, and the bytes are fetched only here, once)."""
    import ray

    ref = boxed_ref[0]
    if _WORKER_RUN.get("ref") != ref.hex():
        payload = ray.get(ref)
        wrong = [n for n, files in payload.items() if _digest(files) != digests.get(n)]
        if wrong:
            raise RuntimeError(f"weights {', '.join(wrong)} arrived with another sha256 than "
                               "the driver's")
        # one folder per set of weights on a node, named by their digests (reused by the node's
        # other workers and later runs; each file written whole, then renamed into place)
        key = hashlib.sha256(repr(sorted(digests.items())).encode()).hexdigest()[:16]
        folder = Path(tempfile.gettempdir()) / f"ocmpc_weights_{key}"
        folder.mkdir(exist_ok=True)
        fields = {}
        for name, files in payload.items():
            for file_name, data in files.items():
                part = folder / f".{file_name}.{os.getpid()}"
                part.write_bytes(data)
                os.replace(part, folder / file_name)
            stem = next(f for f in files if f.endswith(".safetensors"))[: -len(".safetensors")]
            fields[WEIGHTS[name].config_field] = str(folder / stem)
        init_worker(replace(config, **fields))
        _WORKER_RUN["ref"] = ref.hex()


def episode_task(job, config, boxed_ref: list, digests: dict[str, str], init_worker: Callable,
                 run_job: Callable):
    """One episode on a Ray worker: `run_job(job)` in a worker prepared by `init_worker`."""
    _prepare_worker(config, boxed_ref, digests, init_worker)
    return run_job(job)


def resources(job, config) -> Resources:
    """An episode holds its torch threads' CPUs, and a GPU where its method runs on --device
    cuda (the Flow baselines' CEM)."""
    gpu = METHODS[job.method].on_device and config.device.startswith("cuda")
    return Resources(cpus=config.torch_threads, gpus=1.0 if gpu else 0.0)


def run(jobs: list, config, address: str | None, digests: dict[str, str], init_worker: Callable,
        run_job: Callable, num_cpus: int | None = None) -> Iterator[tuple]:
    """Yields (job, run_job's result or None, why it failed) once per job as tasks finish."""
    methods = sorted({j.method for j in jobs})
    with connected(address, num_cpus) as ray:
        boxed = [ray.put(weights_payload(config, methods))] if jobs else [None]
        yield from run_tasks(
            ray, episode_task, jobs,
            lambda j: (j, config, boxed, digests, init_worker, run_job),
            lambda j: resources(j, config),
        )
