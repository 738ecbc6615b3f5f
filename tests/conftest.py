"""Shared fixtures. MuJoCo renders headless through EGL; every test module sees the same
setting.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # two test processes share the cores: one torch (OpenMP) thread each, in the processes they
    # start too; spinning OpenMP teams of two per process on two cores slowed tests ~3x
    os.environ["OMP_NUM_THREADS"] = "1"

import pytest  # noqa: E402

from ocmpc_bringup.demo_graph import dds_environment  # noqa: E402

# this process's own rclpy participants (probes, in-process nodes) load the graph's Fast DDS
# profile at their first creation, as the node processes do
os.environ.update(dds_environment())


# what `make test-fast` leaves out besides the `graph` tests: a test that trains on collected data
# is `slow` by its fixtures; one that trains, compiles or collects otherwise says so itself
TRAINING_FIXTURES = {"tiny_folder", "tiny_data", "annotated"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if TRAINING_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    # the long tests first, so the workers finish together (xdist hands out tests in this order):
    # graphs and training interleaved, as a graph mostly waits (DDS, the simulated arm) while a
    # training test computes; then the quick ones
    graphs = [i for i in items if i.get_closest_marker("graph")]
    slow = [i for i in items if i.get_closest_marker("slow") and not i.get_closest_marker("graph")]
    quick = [i for i in items if not i.get_closest_marker("graph") and not
             i.get_closest_marker("slow")]
    longest = [i for pair in zip(graphs, slow) for i in pair]
    items[:] = longest + graphs[len(slow):] + slow[len(graphs):] + quick


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread_per_worker():
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import torch

        torch.set_num_threads(1)


@pytest.fixture(scope="session")
def cell():
    """One simulated cell for the whole session (each owns a GL context, so share it)."""
    from ocmpc_sim_bridge.push_cell import PushCell

    c = PushCell()
    yield c
    c.close()


@pytest.fixture(scope="session")
def tiny_folder(tmp_path_factory, worker_id):
    """Two tiny collections, `train` and `val`, from the real cell at 64 px (the real collect
    command). Collected once per run: xdist workers share it through their common base folder
    (the first one collects under a lock, the others wait and read)."""
    if worker_id == "master":  # no xdist: this session's own folder
        return _collect_tiny(tmp_path_factory.mktemp("tiny"))
    from filelock import FileLock

    shared = tmp_path_factory.getbasetemp().parent  # this run's, common to its workers
    with FileLock(str(shared / "tiny.lock")):
        if not (shared / "tiny" / "complete").exists():
            _collect_tiny(shared / "tiny")
            (shared / "tiny" / "complete").touch()
    return shared / "tiny"


def _collect_tiny(folder):
    import subprocess
    import sys

    for name, seed, videos in (("train", 0, 12), ("val", 1, 4)):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "ocmpc_sim_bridge.collect",
                "--out",
                str(folder / name),
                "--videos",
                str(videos),
                "--steps",
                "12",
                "--size",
                "64",
                "64",
                "--seed",
                str(seed),
                "--workers",
                "1",
                "--objects",
                "2",
            ],
            check=True,
            capture_output=True,
            env=dict(os.environ, MUJOCO_GL="egl"),
        )
    return folder


@pytest.fixture(scope="session")
def tiny_data(tiny_folder):
    from ocmpc_core.transition_data import TransitionData

    return TransitionData.load(tiny_folder / "train"), TransitionData.load(tiny_folder / "val")
