"""Shared fixtures. MuJoCo renders headless through EGL; every test module sees the same
setting.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from ocmpc_bringup.demo_graph import dds_environment  # noqa: E402

# this process's own rclpy participants (probes, in-process nodes) load the graph's Fast DDS
# profile at their first creation, as the node processes do
os.environ.update(dds_environment())


@pytest.fixture(scope="session")
def cell():
    """One simulated cell for the whole session (each owns a GL context, so share it)."""
    from ocmpc_sim_bridge.push_cell import PushCell

    c = PushCell()
    yield c
    c.close()


@pytest.fixture(scope="session")
def tiny_folder(tmp_path_factory):
    """Two tiny collections, `train` and `val`, from the real cell at 64 px (the real collect
    command).
    """
    import subprocess
    import sys

    folder = tmp_path_factory.mktemp("tiny")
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
