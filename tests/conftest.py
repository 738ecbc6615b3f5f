"""Shared fixtures. MuJoCo renders headless through EGL; every test module sees the same setting."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def cell():
    """One simulated cell for the whole session (each owns a GL context, so share it)."""
    from ocmpc_sim_bridge.push_cell import PushCell

    c = PushCell()
    yield c
    c.close()
