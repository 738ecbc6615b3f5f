"""The simulated Kinect's sensor model: what it does to colour, depth and the told extrinsics."""

import numpy as np
import pytest

from ocmpc_sim_bridge.camera_presets import SimCamera
from ocmpc_sim_bridge.sensor_noise import (
    NONE,
    noise_preset,
    noisy_colour,
    noisy_depth,
    told_extrinsics,
)


def test_no_noise_changes_nothing():
    rgb = np.full((8, 8, 3), 120, np.uint8)
    depth = np.full((8, 8), 0.65, np.float32)
    rng = np.random.default_rng(0)
    assert noisy_colour(rgb, NONE, rng) is rgb
    np.testing.assert_array_equal(noisy_depth(depth, NONE, rng), depth)
    T = np.eye(4)
    np.testing.assert_allclose(told_extrinsics(T, NONE), T)


def test_kinect2_depth_noise_grows_with_distance_and_edges_read_invalid():
    noise = noise_preset("kinect2", invalid_fraction=0.0)
    rng = np.random.default_rng(1)
    near, far = np.full((200, 200), 0.5, np.float32), np.full((200, 200), 1.0, np.float32)
    s_near = np.nanstd(noisy_depth(near, noise, rng) - near)
    s_far = np.nanstd(noisy_depth(far, noise, rng) - far)
    assert 0.001 < s_far < 0.002 and 3.0 < s_far / s_near < 5.0  # ~1.5 mm at 1 m, ~ z^2
    step = np.full((50, 50), 0.65, np.float32)
    step[:, 25:] = 0.61  # a 4 cm object edge
    out = noisy_depth(step, noise, rng)
    edge = np.isnan(out[:, 24:26]).mean()
    assert 0.3 < edge < 0.7 and not np.isnan(out[:, :20]).any()


def test_kinect2_colour_noise_and_dropouts_and_calibration_error():
    noise = noise_preset("kinect2")
    rng = np.random.default_rng(2)
    rgb = np.full((100, 100, 3), 128, np.uint8)
    out = noisy_colour(rgb, noise, rng).astype(float)
    assert 1.0 < (out - out.mean()).std() < 5.0
    dropouts = np.isnan(noisy_depth(np.full((300, 300), 0.65, np.float32), noise, rng)).mean()
    assert 0.002 < dropouts < 0.01
    T = np.eye(4)
    told = told_extrinsics(T, noise)
    assert abs(told[0, 3] - 0.003) < 1e-12
    angle = np.degrees(np.arccos(np.clip((np.trace(told[:3, :3]) - 1) / 2, -1, 1)))
    assert abs(angle - 0.2) < 1e-6


def test_16uc1_depth_is_millimetres_with_zero_for_invalid():
    cam = SimCamera(
        "model",
        noise=noise_preset("kinect2", invalid_fraction=0.2),
        noise_name="kinect2",
        depth_encoding="16UC1",
    )
    depth = np.full((64, 64), 0.65, np.float32)
    _, d = cam.sensor_frame(np.zeros((64, 64, 3), np.uint8), depth, np.random.default_rng(3))
    assert d.dtype == np.uint16 and 0.1 < (d == 0).mean() < 0.3
    assert abs(np.median(d[d > 0]) - 650) <= 1


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="unknown noise"):
        noise_preset("webcam")
    with pytest.raises(ValueError, match="unknown camera"):
        SimCamera("kinect1")
    with pytest.raises(ValueError, match="depth_encoding"):
        SimCamera("model", depth_encoding="8UC1")
    with pytest.raises(ValueError, match="non-negative"):
        noise_preset("kinect2", colour_sigma=-1.0)
