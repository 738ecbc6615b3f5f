"""The MPC loop core with the shipped models on the simulated cell, in-process (images only after
the start).
"""

import numpy as np
import pytest

from ocmpc_models.correction_model import CorrectionModel
from ocmpc_models.forward_model import ForwardModel
from ocmpc_planner.mpc import ObjectCentricMPC


@pytest.mark.parametrize(
    "n_objects, offsets", [(1, [[0.10, -0.06]]), (2, [[0.08, 0.0], [-0.04, 0.05]])]
)
def test_closed_loop_brings_objects_closer_to_the_goal(cell, n_objects, offsets):
    model, correction = (
        ForwardModel.load("models/forward_in"),
        CorrectionModel.load("models/correction"),
    )
    states = cell.reset(seed=5, n_objects=n_objects)
    goal = cell.poses()
    goal[:, :2] = np.clip(goal[:, :2] + np.array(offsets), [0.48, -0.17], [0.82, 0.17])
    goal_px = cell.camera.project(np.column_stack([goal[:, :2], [o.height for o in cell.objects]]))
    mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, correction, seed=0)
    mpc.start(
        cell.render().rgb, np.array([s.pixel for s in states]), cell.goal_image(goal), goal_px
    )
    start = np.linalg.norm(cell.poses()[:, :2] - goal[:, :2], axis=1).mean()
    for _ in range(15):
        push, predicted, record = mpc.plan()
        cell.config.envelope.check(*push)
        search = mpc.config.stall_cem if mpc.widened else mpc.config.cem
        assert len(record.history) == search.iterations
        cell.push(*push)
        mpc.observe(cell.render().rgb, predicted)
    end = np.linalg.norm(cell.poses()[:, :2] - goal[:, :2], axis=1).mean()
    tracked = np.linalg.norm(
        mpc.pixels_to_metres(mpc.tracker.b) - cell.poses()[:, :2], axis=1
    ).max()
    print(
        f"{n_objects} object(s): mean distance to goal {start:.3f} -> {end:.3f} m, tracking error "
        f"{tracked:.3f} m"
    )
    assert end < 0.8 * start  # measurably closer; success rates are the benchmark's job (issue 6)
    assert tracked < 0.01


def test_a_stalled_estimate_widens_the_search_until_it_improves(cell):
    """No progress for stall_steps plans -> the wider CEM (stall_cem); progress -> the paper's."""
    model = ForwardModel.load("models/forward_in")
    states = cell.reset(seed=5, n_objects=2)
    goal = cell.poses()
    goal[:, 0] += 0.08
    goal_px = cell.camera.project(np.column_stack([goal[:, :2], [o.height for o in cell.objects]]))
    mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None, seed=0)
    rgb, centres = cell.render().rgb, np.array([s.pixel for s in states])
    mpc.start(rgb, centres, cell.goal_image(goal), goal_px)
    iterations = []
    for _ in range(mpc.config.stall_steps + 2):  # the objects never move
        iterations.append(len(mpc.plan()[2].history))
        mpc.set_observation(rgb, centres)
    cem, wide = mpc.config.cem, mpc.config.stall_cem
    assert wide.samples > cem.samples and wide.iterations > cem.iterations
    n = mpc.config.stall_steps
    assert iterations == [cem.iterations] * n + [wide.iterations] * 2 and mpc.widened
    closer = centres + 0.5 * (goal_px - centres)  # the estimate improves: back to the paper's
    mpc.set_observation(rgb, closer)
    assert len(mpc.plan()[2].history) == cem.iterations and not mpc.widened
