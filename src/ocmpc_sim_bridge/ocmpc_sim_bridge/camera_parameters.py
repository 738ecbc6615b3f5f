"""The simulated camera's ROS parameters (sim_bridge, goal_publisher): preset, size, depth
encoding, noise; declared with ranges and read into a `SimCamera`."""

from __future__ import annotations

from dataclasses import fields

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ocmpc_core.node_runtime import float_range, int_range

from .camera_presets import (
    DEFAULT_DEPTH_ENCODING,
    DEFAULT_PRESET,
    DEPTH_ENCODINGS,
    PRESETS,
    SimCamera,
)
from .sensor_noise import PRESETS as NOISE_PRESETS
from .sensor_noise import SensorNoise, noise_preset

_NOISE_LIMITS = {
    "depth_sigma_at_1m_m": 0.05,
    "edge_jump_m": 1.0,
    "edge_invalid_probability": 1.0,
    "invalid_fraction": 1.0,
    "colour_sigma": 50.0,
    "exposure_sigma": 0.5,
    "extrinsic_offset_m": 0.1,
    "extrinsic_rotation_deg": 10.0,
}


def declare_camera_parameters(node: Node) -> None:
    d = node.declare_parameter
    d(
        "camera",
        DEFAULT_PRESET,
        ParameterDescriptor(
            description=f"camera preset: {', '.join(PRESETS)} (model = the models' 128 px view)"
        ),
    )
    d("image_width", 0, int_range("image width (px); 0: the preset's", 0, 1920))
    d("image_height", 0, int_range("image height (px); 0: the preset's", 0, 1080))
    d(
        "depth_encoding",
        DEFAULT_DEPTH_ENCODING,
        ParameterDescriptor(
            description="16UC1 (millimetres, 0 = invalid, as the Kinect V2 drivers) or 32FC1 "
            "(metres, NaN = invalid)"
        ),
    )
    d(
        "noise",
        "kinect2",
        ParameterDescriptor(
            description=f"sensor noise: {', '.join(NOISE_PRESETS)}; the values below apply to "
            "kinect2"
        ),
    )
    kinect = NOISE_PRESETS["kinect2"]
    for f in fields(SensorNoise):
        d(
            f"noise_{f.name}",
            float(getattr(kinect, f.name)),
            float_range(f"kinect2 noise: {f.name}", 0.0, _NOISE_LIMITS[f.name]),
        )


def read_camera_parameters(node: Node) -> SimCamera:
    p = lambda name: node.get_parameter(name).value  # noqa: E731
    name = str(p("noise"))
    if name not in NOISE_PRESETS:
        raise ValueError(
            f"parameter 'noise' must be one of {', '.join(NOISE_PRESETS)}, got '{name}'"
        )
    noise = (
        noise_preset(name)
        if name == "none"
        else noise_preset(
            name, **{f.name: float(p(f"noise_{f.name}")) for f in fields(SensorNoise)}
        )
    )
    encoding = str(p("depth_encoding"))
    if encoding not in DEPTH_ENCODINGS:
        raise ValueError(
            f"parameter 'depth_encoding' must be one of {DEPTH_ENCODINGS}, got '{encoding}'"
        )
    camera = str(p("camera"))
    if camera not in PRESETS:
        raise ValueError(f"parameter 'camera' must be one of {', '.join(PRESETS)}, got '{camera}'")
    for side in ("image_width", "image_height"):
        if 0 < int(p(side)) < 16:
            raise ValueError(f"parameter '{side}': {side} must be 0 (the preset's) or at least 16")
    return SimCamera(camera, int(p("image_width")), int(p("image_height")), noise, name, encoding)
