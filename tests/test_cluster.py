"""`benchmark --ray` and `collect --ray` on a local Ray instance of 2 CPUs (issue 28): the same
episodes as local worker processes, and a worker killed by its pid mid-run loses nothing and
writes nothing twice."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from test_collection import _read_all  # the shards' arrays, as the collection test reads them

from ocmpc_core.push_dataset import complete_shards
from ocmpc_core.ray_tasks import ClusterError, Resources, connected, run_tasks
from ocmpc_evaluation import benchmark

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray_instance")]  # one instance


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance (2 CPUs) for the module; the commands use it as it is."""
    pytest.importorskip("ray")
    with connected(None, num_cpus=2) as ray:
        yield ray


def _task_pids(title: str) -> list[int]:
    """Pids of this test's Ray workers running a task of this function now (Ray titles them
    `ray::NAME`; ours are children of the raylet this process started, so another Ray run on
    the machine is left alone)."""
    out = subprocess.run(["ps", "-eo", "pid=,ppid=,args="], capture_output=True,
                         text=True).stdout
    rows = [line.split(None, 2) for line in out.splitlines() if len(line.split()) >= 3]
    parent = {int(pid): int(ppid) for pid, ppid, _ in rows}
    return [int(pid) for pid, ppid, args in rows if args.split()[0] == f"ray::{title}"
            and parent.get(int(ppid)) == os.getpid()]


class Killer(threading.Thread):
    """SIGKILLs one worker running `title` once `ready()` holds; `killed` is its pid."""

    def __init__(self, title: str, ready) -> None:
        super().__init__(daemon=True)
        self.title, self.ready, self.killed = title, ready, None
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            pids = _task_pids(self.title) if self.ready() else []
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                self.killed = pids[0]
                return
            time.sleep(0.05)


ARGS = ["--scenario", "one_object", "--method", "ocmpc,analytic", "--episodes", "3",
        "--steps", "3", "--no-compile", "--no-progress", "--seed", "40"]


def _episodes(path) -> dict:
    """Each logged episode's outcome (its timings left out), by (scenario, method, seed)."""
    from ocmpc_evaluation.episode_log import record_from_json

    records = [record_from_json(json.loads(line)) for line in path.read_text().splitlines()[1:]]
    return {(r.scenario, r.method, r.seed): r.outcome() for r in records}


def test_benchmark_on_ray_matches_local_workers_and_survives_a_killed_worker(
        ray_instance, tmp_path):
    local = tmp_path / "local.jsonl"
    benchmark.main([*ARGS, "--workers", "2", "--episode-log", str(local)])
    on_ray = tmp_path / "ray.jsonl"
    # kill a worker while it runs an episode, after the first episode has been logged
    killer = Killer("episode_task", lambda: on_ray.exists() and
                    len(on_ray.read_text().splitlines()) >= 2)
    killer.start()
    benchmark.main([*ARGS, "--ray", "--episode-log", str(on_ray)])
    killer.stop.set()
    assert killer.killed, "no worker was killed mid-run: the test did not test a failure"
    lines = on_ray.read_text().splitlines()[1:]
    keys = [(r["scenario"], r["method"], r["seed"]) for r in map(json.loads, lines)]
    assert len(keys) == len(set(keys)) == 6, keys  # every episode exactly once
    ours, theirs = _episodes(on_ray), _episodes(local)
    assert ours.keys() == theirs.keys()
    for key, outcome in theirs.items():  # the same distances after every push (to 1e-5 m)
        assert ours[key] == outcome, key


def _fails(x: int) -> int:
    if x == 1:
        raise ValueError("bad item 1")
    return x * 10


def test_a_task_that_raises_is_reported_by_item_and_the_others_finish(ray_instance):
    # the workers cannot import this test module: ship the function itself
    ray_instance.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    got = {item: (out, why) for item, out, why in
           run_tasks(ray_instance, _fails, range(4), lambda x: (x,), lambda x: Resources())}
    assert {k: v[0] for k, v in got.items()} == {0: 0, 1: None, 2: 20, 3: 30}, got
    assert "ValueError: bad item 1" in got[1][1]


def _dies(x: int) -> int:
    if x == 2:
        os._exit(1)  # the worker process dies on every try
    return x


def test_a_task_whose_worker_dies_on_every_try_is_reported_after_its_retries(ray_instance):
    ray_instance.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    got = {item: (out, why) for item, out, why in run_tasks(
        ray_instance, _dies, range(4), lambda x: (x,), lambda x: Resources(max_retries=1))}
    assert {k: v[0] for k, v in got.items()} == {0: 0, 1: 1, 2: None, 3: 3}, got
    assert "died" in got[2][1].lower() or "crash" in got[2][1].lower(), got[2][1]


COLLECT = ["--videos", "8", "--videos-per-shard", "2", "--steps", "6", "--size", "64", "64",
           "--seed", "5"]


def test_collect_on_ray_writes_every_video_once_after_a_killed_worker(ray_instance, tmp_path):
    from ocmpc_sim_bridge import collect

    on_ray = tmp_path / "ray"
    killer = Killer("shard_task", lambda: len(complete_shards(on_ray)) >= 1)
    killer.start()
    assert collect.main(["--out", str(on_ray), *COLLECT, "--ray"]) == 0
    killer.stop.set()
    assert killer.killed, "no worker was killed mid-run: the test did not test a failure"
    assert not list(on_ray.glob("*.partial"))
    ours = _read_all(on_ray)
    assert sorted(ours["video_index"].tolist()) == list(range(8))  # each video exactly once
    local = tmp_path / "local"
    subprocess.run([sys.executable, "-m", "ocmpc_sim_bridge.collect", "--out", str(local),
                    *COLLECT, "--workers", "2"], check=True, capture_output=True)
    theirs = _read_all(local)
    a, b = np.argsort(ours["video_index"]), np.argsort(theirs["video_index"])
    for key in ("images", "actions_m", "centres_px"):
        np.testing.assert_array_equal(ours[key][a], theirs[key][b])


def test_without_ray_the_error_names_the_install_command(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ClusterError, match=r"pip install 'ray==\d"):
        with connected(None):
            pass
