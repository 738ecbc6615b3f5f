"""The Sawyer's kinematics and the finger-tip IK the push executor will use (issue 13)."""

import numpy as np
import pytest

from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_sawyer.finger_ik import FingerIK
from ocmpc_sawyer.sawyer_kinematics import CHAIN, JOINT_NAMES, LOWER, UPPER, VELOCITY_LIMITS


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


def test_joint_trajectories_are_timed_from_the_velocity_limits_and_checked_like_a_controller():
    from ocmpc_sawyer.joint_trajectory import (
        TrajectoryRejected,
        check_trajectory,
        sample,
        time_path,
    )

    start = np.zeros(7)
    path = np.array([[0.3, 0, 0, 0, 0, 0, 0], [0.3, 0, 0, 0, 0, 0, 1.0]])
    times = time_path(np.vstack([start[None], path]), speed_ratio=0.5)[1:]
    assert np.allclose(times, [0.3 / (0.5 * 1.74), 0.3 / (0.5 * 1.74) + 1.0 / (0.5 * 4.545)])
    check_trajectory(list(JOINT_NAMES), times, path, start)
    q, v = sample(times, path, start, times[0] / 2)
    assert np.allclose(q[0], 0.15) and np.isclose(v[0], 0.5 * 1.74)
    with pytest.raises(TrajectoryRejected, match="right_j0 at .* exceeds its 1.74 rad/s"):
        check_trajectory(list(JOINT_NAMES), times / 3, path, start)
    with pytest.raises(TrajectoryRejected, match="outside"):
        check_trajectory(list(JOINT_NAMES), times, path + [4.0, 0, 0, 0, 0, 0, 0], start)
    with pytest.raises(TrajectoryRejected, match="joint names"):
        check_trajectory(list(reversed(JOINT_NAMES)), times, path, start)
    with pytest.raises(TrajectoryRejected, match="increasing"):
        check_trajectory(list(JOINT_NAMES), times[::-1], path, start)


@pytest.mark.slow
def test_the_simulated_arm_strokes_where_it_is_asked_without_touching_anything_else():
    """50 free strokes by the Sawyer in the cell (issue 13's accuracy row): the simulated finger
    tip at the stroke's start and end within 5 mm of the requested points; no link but the finger
    touches the table or an object."""
    from ocmpc_sawyer.push_path import PushPathConfig
    from ocmpc_sim_bridge.push_cell import CellConfig, PushCell

    cell = PushCell(CellConfig(robot="sawyer"))
    try:
        cell.reset(3, n_objects=1)
        cell.set_poses(np.array([[10.0, 0.0, 0.0]]))  # the object far away: free strokes
        env, rng = cell.config.envelope, np.random.default_rng(7)
        errors, contacts = [], 0
        for _ in range(50):
            start = rng.uniform([env.x_min, env.y_min], [env.x_max, env.y_max])
            angle = rng.uniform(-np.pi, np.pi)
            end = np.clip(start + 0.05 * np.array([np.cos(angle), np.sin(angle)]),
                          [env.x_min, env.y_min], [env.x_max, env.y_max])
            done, (first, last) = cell.arm.push(start, end, 0.0, PushPathConfig(), 0.3)
            errors.append([np.linalg.norm(done.tip_at[first][:2] - start),
                           np.linalg.norm(done.tip_at[last][:2] - end)])
            contacts += done.link_contacts
            assert np.linalg.norm(cell.arm.tip() - cell.arm.ik.forward(cell.arm.park_q)[0]) < 0.01
        errors = 1000 * np.array(errors)
        print(f"stroke start error median {np.median(errors[:, 0]):.2f} mm (max "
              f"{errors[:, 0].max():.2f}), end median {np.median(errors[:, 1]):.2f} mm (max "
              f"{errors[:, 1].max():.2f})")
        assert errors.max() < 5.0 and contacts == 0
    finally:
        cell.close()


def test_a_push_by_the_simulated_arm_moves_the_object_and_is_refused_on_top_of_it():
    from ocmpc_sim_bridge.push_cell import CellConfig, PushCell

    cell = PushCell(CellConfig(robot="sawyer"))
    try:
        cell.reset(0, n_objects=1, shapes=("cylinder",), poses=np.array([[0.65, 0.0, 0.0]]))
        radius = cell.objects[0].radius
        before = cell.poses()[0]
        out = cell.push([0.65 - radius - 0.02, 0.0], [0.65 - radius + 0.03, 0.0])
        after = cell.poses()[0]
        assert out.executed, out.reason
        assert after[0] - before[0] > 0.01 and abs(after[1] - before[1]) < 0.01, (before, after)
        assert cell.last_execution.link_contacts == 0
        refused = cell.push(after[:2], after[:2] + [0.03, 0.0])
        assert not refused.executed and "lies on an object" in refused.reason
        assert np.allclose(cell.poses()[0], after, atol=1e-4)
    finally:
        cell.close()
