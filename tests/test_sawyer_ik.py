"""The Sawyer's kinematics and the finger-tip IK the push executor will use (issue 13)."""

import numpy as np
import pytest
from ocmpc_sawyer.finger_ik import FingerIK
from ocmpc_sawyer.sawyer_kinematics import CHAIN, JOINT_NAMES, LOWER, UPPER, VELOCITY_LIMITS

from ocmpc_core.push_envelope import PushEnvelope


def test_the_chain_carries_the_urdf_limits():
    assert [j.name for j in CHAIN] == list(JOINT_NAMES)
    assert (CHAIN[0].lower, CHAIN[0].upper, CHAIN[0].velocity) == (-3.0503, 3.0503, 1.74)
    assert (CHAIN[6].lower, CHAIN[6].upper, CHAIN[6].velocity) == (-4.7124, 4.7124, 4.545)
    assert np.all(LOWER < UPPER) and np.all(VELOCITY_LIMITS > 0)


@pytest.fixture(scope="module")
def ik():
    return FingerIK()


def test_every_point_of_the_push_envelope_is_reached_finger_down_within_limits(ik):
    env = PushEnvelope()
    points = [
        (x, y, z)
        for x in np.linspace(env.x_min, env.x_max, 7)
        for y in np.linspace(env.y_min, env.y_max, 7)
        for z in (0.01, 0.15)  # stroke height and the safe height above it
    ]
    for p in points:
        result = ik.solve(np.array(p))
        assert result.reached, (p, result)
        assert np.all(result.q >= LOWER - 1e-9) and np.all(result.q <= UPPER + 1e-9), result.q
        tip, axis = ik.forward(result.q)  # checked on the model, not on the solver's word
        assert np.linalg.norm(tip - p) < ik.config.tolerance_m, (p, tip)
        assert axis[2] < -np.cos(ik.config.tolerance_rad), axis


def test_a_point_out_of_reach_is_reported_unreachable(ik):
    result = ik.solve(np.array([1.6, 0.0, 0.01]))
    assert not result.reached and result.position_error_m > 0.1


def test_a_seed_from_the_previous_waypoint_keeps_the_path_continuous(ik):
    start = ik.solve(np.array([0.6, -0.1, 0.01]))
    step = ik.solve(np.array([0.605, -0.1, 0.01]), seed=start.q)
    assert step.reached and np.abs(step.q - start.q).max() < 0.1  # rad, for a 5 mm step


def test_a_push_path_is_solved_waypoint_by_waypoint_or_refused_naming_the_waypoint(ik):
    from ocmpc_sawyer.push_path import PushPathConfig, Unreachable, solve_path, tip_path

    config = PushPathConfig()
    path = tip_path([0.55, 0.1], [0.59, 0.07], 0.0, config)
    assert np.allclose(path[0], [0.55, 0.1, config.safe_height_m])
    assert np.allclose(path[-1], [0.59, 0.07, config.safe_height_m])
    stroke = path[np.isclose(path[:, 2], config.contact_height_m)]
    assert np.allclose(stroke[[0, -1], :2], [[0.55, 0.1], [0.59, 0.07]])
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= config.step_m + 1e-9
    joints = solve_path(ik, path)
    assert joints.shape == (len(path), 7)
    for q, p in zip(joints, path):
        assert np.linalg.norm(ik.forward(q)[0] - p) < ik.config.tolerance_m
    with pytest.raises(Unreachable, match="waypoint 0 of .* out of reach"):
        solve_path(ik, tip_path([1.5, 0.0], [1.55, 0.0], 0.0, config))
