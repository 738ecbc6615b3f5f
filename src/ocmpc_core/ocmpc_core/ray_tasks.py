"""The one way ocmpc spreads work over a Ray cluster (`benchmark --ray`, `collect --ray`).

Ray is optional: it is imported only when a command is given `--ray`, and a missing install is
a `ClusterError` that names the command to install it. Each item becomes one Ray task with its
declared resources; tasks are retried elsewhere when their worker dies (`max_retries`), an
exception raised by the work itself is not retried, and `run_tasks` yields every item exactly once,
in completion order, with its result or the reason it failed, so the driver alone writes results
(episode log, shards) and nothing is written twice. Without an address a local Ray instance is
started (a one-machine "cluster"); `auto` or `ray://` / `host:port` join a running one.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

RAY_PIN = "ray==2.61.0"  # the version requirements.txt pins; a cluster's nodes run the same
INSTALL_HINT = f"pip install '{RAY_PIN}'"
# what every worker process needs, wherever it runs (a local instance inherits the rest of the
# driver's environment: the sourced workspace)
WORKER_ENV = {"MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}


class ClusterError(RuntimeError):
    """Ray is missing, or the cluster cannot be reached."""


def import_ray():
    try:
        import ray
    except ImportError:
        raise ClusterError(f"--ray needs Ray, which is not installed here: {INSTALL_HINT} "
                           "(the same version on every node of the cluster)") from None
    return ray


@dataclass(frozen=True)
class Resources:
    """What one task holds while it runs (Ray schedules by these; a GPU task waits for a GPU)."""

    cpus: float = 1.0
    gpus: float = 0.0
    max_retries: int = 3  # tries after the first when the worker process dies
    options: dict = field(default_factory=dict)  # any other `.options(...)` of Ray's


@contextlib.contextmanager
def connected(address: str | None, num_cpus: int | None = None) -> Iterator[object]:
    """Ray, initialised for the block: a new local instance (address None or "local", with
    `num_cpus` if given) or the cluster at `address`; an instance this process already has is
    used as it is (and left running)."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    local = address in (None, "", "local")
    try:
        ray.init(
            address="local" if local else address,
            num_cpus=num_cpus if local else None,
            include_dashboard=False,
            runtime_env={"env_vars": {**WORKER_ENV, **(_pythonpath() if local else {})}},
            logging_level="WARNING",
            log_to_driver=False,
        )
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise ClusterError(f"cannot reach the Ray cluster at {address!r}: {e}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _pythonpath() -> dict[str, str]:
    """The driver's PYTHONPATH (the sourced workspace), for the workers of a local instance; a
    cluster's nodes have their own (their workspace, sourced where `ray start` ran)."""
    path = os.environ.get("PYTHONPATH")
    return {"PYTHONPATH": path} if path else {}


def run_tasks(
    ray,
    fn: Callable,
    items: Iterable,
    args_of: Callable[[object], tuple],
    resources_of: Callable[[object], Resources],
    in_flight: int | None = None,
) -> Iterator[tuple[object, object, str]]:
    """Run `fn(*args_of(item))` as one Ray task per item; yields (item, result, "") or
    (item, None, why) once per item as tasks finish. At most `in_flight` tasks are submitted at
    a time (default: twice the cluster's CPUs), so results stream to the driver."""
    remote = ray.remote(fn)
    queue = list(items)
    limit = in_flight or max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    pending: dict = {}
    while queue or pending:
        while queue and len(pending) < limit:
            item = queue.pop(0)
            r = resources_of(item)
            ref = remote.options(num_cpus=r.cpus, num_gpus=r.gpus, max_retries=r.max_retries,
                                 retry_exceptions=False, **r.options).remote(*args_of(item))
            pending[ref] = item
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            item = pending.pop(ref)
            try:
                yield item, ray.get(ref), ""
            except ray.exceptions.RayError as e:  # the work raised, or its retries ran out
                yield item, None, _reason(e)


def _reason(e: Exception) -> str:
    """One line for a failed task: the work's own exception, or how the worker died."""
    cause = getattr(e, "cause", None)
    if cause is not None and not isinstance(cause, type(e)):
        return f"{type(cause).__name__}: {cause}"
    return f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
