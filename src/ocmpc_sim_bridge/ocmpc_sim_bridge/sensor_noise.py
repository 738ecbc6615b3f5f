"""What a Kinect V2 does to the rendered cell: depth noise, invalid depth pixels, colour noise, a
per-frame exposure gain, and an extrinsic calibration error (the pose the graph is told is off).

`noise="none"` keeps the renderer's perfect frames (data collection, fast tests); `"kinect2"` is
the graph's default. Depth noise grows with the square of the distance (time-of-flight: about
1.5 mm at 1 m); invalid pixels (0 in 16UC1, NaN in 32FC1) appear at depth discontinuities (flying
pixels, shadows) and at random. Values are typical, not a calibration of one device.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ocmpc_core.camera_model import rotation_from_quaternion


@dataclass(frozen=True)
class SensorNoise:
    depth_sigma_at_1m_m: float = 0.0015
    edge_jump_m: float = 0.01  # a neighbour this much nearer/farther makes a pixel a flying pixel
    edge_invalid_probability: float = 0.5  # such pixels read invalid this often
    invalid_fraction: float = 0.005  # random dropouts
    colour_sigma: float = 3.0  # per-pixel colour noise, 0..255 scale
    exposure_sigma: float = 0.03  # per-frame gain ~ N(1, sigma)
    extrinsic_offset_m: float = 0.003  # the told camera position is off by this (along x)
    extrinsic_rotation_deg: float = 0.2  # and turned by this about the optical axis

    def __post_init__(self) -> None:
        if (
            min(
                self.depth_sigma_at_1m_m,
                self.edge_jump_m,
                self.edge_invalid_probability,
                self.invalid_fraction,
                self.colour_sigma,
                self.exposure_sigma,
                self.extrinsic_offset_m,
                self.extrinsic_rotation_deg,
            )
            < 0
        ):
            raise ValueError(f"noise parameters must be non-negative: {self}")
        if self.edge_invalid_probability > 1 or self.invalid_fraction > 1:
            raise ValueError("probabilities must be at most 1")


NONE = SensorNoise(0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
PRESETS = {"none": NONE, "kinect2": SensorNoise()}


def noise_preset(name: str, **overrides: float) -> SensorNoise:
    if name not in PRESETS:
        raise ValueError(f"unknown noise '{name}' (known: {', '.join(PRESETS)})")
    return replace(PRESETS[name], **overrides)


def _gaussian(shape: tuple[int, ...], dtype, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """N(0, sigma) per element from OpenCV's generator (3-5x faster than numpy's at Kinect sizes,
    which kept qhd frames ~30 ms from the graph), seeded from `rng` so runs stay reproducible."""
    cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
    return cv2.randn(np.empty(shape, dtype), 0.0, float(sigma))


def noisy_colour(
    rgb: np.ndarray, noise: SensorNoise, rng: np.random.Generator, gain: float = 1.0
) -> np.ndarray:
    """Colour frame with an exposure gain (per frame) and per-pixel noise; uint8 like the input."""
    if noise.colour_sigma == 0 and noise.exposure_sigma == 0 and gain == 1.0:
        return rgb
    g = gain * (1.0 + noise.exposure_sigma * rng.standard_normal())
    out = rgb.astype(np.float32)
    out *= np.float32(g)
    if noise.colour_sigma:
        out += _gaussian(rgb.shape, np.float32, noise.colour_sigma, rng)
    return np.clip(np.rint(out, out=out), 0, 255, out=out).astype(np.uint8)


def noisy_depth(depth: np.ndarray, noise: SensorNoise, rng: np.random.Generator) -> np.ndarray:
    """Depth (metres, float32) with distance-dependent noise; invalid pixels are NaN."""
    clean = np.ascontiguousarray(depth, dtype=np.float32)
    out = clean.copy()
    if noise.depth_sigma_at_1m_m:
        out += noise.depth_sigma_at_1m_m * clean**2 * _gaussian(clean.shape, np.float32, 1.0, rng)
    invalid = np.zeros(out.shape, dtype=bool)
    if noise.edge_invalid_probability:
        # a 4-neighbour more than edge_jump_m nearer or farther: max/min over the cross
        cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
        hi = cv2.dilate(clean, cross, borderType=cv2.BORDER_REPLICATE)
        lo = cv2.erode(clean, cross, borderType=cv2.BORDER_REPLICATE)
        jump = (hi - clean > noise.edge_jump_m) | (clean - lo > noise.edge_jump_m)
        p_edge = noise.edge_invalid_probability
        invalid |= jump & (rng.random(out.shape, dtype=np.float32) < p_edge)
    if noise.invalid_fraction:
        invalid |= rng.random(out.shape, dtype=np.float32) < noise.invalid_fraction
    out[invalid] = np.nan
    return out


def told_extrinsics(T_base_camera: np.ndarray, noise: SensorNoise) -> np.ndarray:
    """The camera pose the graph is told: the true one moved and turned by the calibration
    error."""
    angle = np.radians(noise.extrinsic_rotation_deg)
    turn = rotation_from_quaternion([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])
    T = T_base_camera.copy()
    T[:3, :3] = T[:3, :3] @ turn  # about the optical axis
    T[0, 3] += noise.extrinsic_offset_m
    return T
