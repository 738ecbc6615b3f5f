"""The cameras the simulated cell can carry: the models' own 128 px view and the Kinect V2 modes.

Kinect V2 colour intrinsics (typical factory values): fx = fy = 1081.37 px, principal point at the
image centre (959.5, 539.5) at 1920x1080 (hd); qhd (960x540) halves them. The sd mode (512x424)
is the depth/IR camera (fx = fy ~ 365.5). The cell's cameras have square pixels and a centred
principal point, so a preset is its size and vertical field of view; the Kinect hangs 0.65 m above
the table so that the models' table square (`ocmpc_core.model_view`) fits in every mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .push_cell import CellConfig
from .sensor_noise import NONE, SensorNoise, noisy_colour, noisy_depth, told_extrinsics


@dataclass(frozen=True)
class CameraPreset:
    width: int
    height: int
    fy_px: float  # focal length in pixels at this size
    camera_height_m: float

    @property
    def fovy_deg(self) -> float:
        return math.degrees(2 * math.atan(self.height / 2 / self.fy_px))


_MODEL_FOVY = 53.8
PRESETS: dict[str, CameraPreset] = {
    "model": CameraPreset(128, 128, 64 / math.tan(math.radians(_MODEL_FOVY / 2)), 0.6),
    "kinect2_hd": CameraPreset(1920, 1080, 1081.37, 0.65),
    "kinect2_qhd": CameraPreset(960, 540, 1081.37 / 2, 0.65),
    "kinect2_sd": CameraPreset(512, 424, 365.5, 0.65),
}
DEFAULT_PRESET = "kinect2_qhd"  # the graph's default camera; in-process tools default to "model"


def cell_config(
    camera: str = "model", width: int = 0, height: int = 0, base: CellConfig | None = None
) -> CellConfig:
    """The cell's config with the `camera` preset; `width`, `height` (non-zero) override its size
    with the same vertical field of view (square pixels)."""
    if camera not in PRESETS:
        raise ValueError(f"unknown camera '{camera}' (known: {', '.join(PRESETS)})")
    preset = PRESETS[camera]
    return replace(
        base or CellConfig(),
        image_width=int(width or preset.width),
        image_height=int(height or preset.height),
        fovy_deg=preset.fovy_deg,
        camera_height_m=preset.camera_height_m,
    )


DEPTH_ENCODINGS = ("32FC1", "16UC1")
# what the Kinect V2 drivers publish (iai_kinect2, kinect2_ros2): millimetres, 0 = invalid; half
# the bytes of 32FC1 per frame
DEFAULT_DEPTH_ENCODING = "16UC1"


@dataclass(frozen=True)
class SimCamera:
    """The cell's camera as a sensor: its preset, size, noise and how depth is encoded."""

    camera: str = "model"
    width: int = 0  # 0: the preset's
    height: int = 0
    noise: SensorNoise = NONE
    noise_name: str = "none"
    depth_encoding: str = DEFAULT_DEPTH_ENCODING  # 16UC1 millimetres (0 invalid) or 32FC1 metres

    def __post_init__(self) -> None:
        if self.camera not in PRESETS:
            raise ValueError(f"unknown camera '{self.camera}' (known: {', '.join(PRESETS)})")
        if self.depth_encoding not in DEPTH_ENCODINGS:
            raise ValueError(
                f"depth_encoding must be one of {DEPTH_ENCODINGS}, got '{self.depth_encoding}'"
            )

    def cell_config(self, base: CellConfig | None = None) -> CellConfig:
        return cell_config(self.camera, self.width, self.height, base)

    def sensor_frame(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None,
        rng: np.random.Generator,
        gain: float = 1.0,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """A clean rendered frame as the sensor delivers it (depth in `depth_encoding`)."""
        rgb = noisy_colour(rgb, self.noise, rng, gain)
        if depth is None:
            return rgb, None
        d = noisy_depth(depth, self.noise, rng)
        if self.depth_encoding == "16UC1":
            mm = np.nan_to_num(d * np.float32(1000.0), nan=0.0, posinf=0.0, neginf=0.0)
            return rgb, np.clip(np.rint(mm, out=mm), 0, 65535, out=mm).astype(np.uint16)
        return rgb, d

    def told_extrinsics(self, T_base_camera: np.ndarray) -> np.ndarray:
        return told_extrinsics(T_base_camera, self.noise)
