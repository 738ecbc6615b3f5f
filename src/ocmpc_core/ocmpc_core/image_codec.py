"""The one sensor_msgs/Image <-> numpy codec of the project (cv_bridge is not available
everywhere).

Decoding reads only attributes (height, width, encoding, is_bigendian, step, data), so it works on
real messages and on stand-ins alike; it honours row padding (`step`) and the big-endian flag and
rejects malformed images with an `ImageDecodeError` that names what is wrong. Encoding builds
`data` through `array.frombytes` (assigning an ndarray to `msg.data` costs ~50-100 ms at 640x480).
"""

from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class _Format:
    dtype: str
    channels: int


ENCODINGS: dict[str, _Format] = {
    "rgb8": _Format("u1", 3),
    "bgr8": _Format("u1", 3),
    "rgba8": _Format("u1", 4),
    "bgra8": _Format("u1", 4),
    "mono8": _Format("u1", 1),
    "8UC1": _Format("u1", 1),
    "mono16": _Format("u2", 1),
    "16UC1": _Format("u2", 1),
    "32FC1": _Format("f4", 1),
}
COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("32FC1", "16UC1", "mono16")


class ImageDecodeError(ValueError):
    """An Image message that cannot be turned into an array; the message says why."""


def decode(msg) -> np.ndarray:
    """Image message -> (H, W) or (H, W, C) array in the message's own encoding (native byte
    order).
    """
    encoding = str(msg.encoding)
    fmt = ENCODINGS.get(encoding)
    if fmt is None:
        raise ImageDecodeError(
            f"unsupported encoding '{encoding}' (supported: {', '.join(ENCODINGS)})"
        )
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageDecodeError(f"zero-size image ({width}x{height})")
    itemsize = np.dtype(fmt.dtype).itemsize
    row_bytes = width * fmt.channels * itemsize
    if step < row_bytes:
        raise ImageDecodeError(f"step {step} is smaller than width*channels*bytes = {row_bytes}")
    if step % itemsize:
        raise ImageDecodeError(
            f"step {step} is not a multiple of the {itemsize}-byte pixel element"
        )
    buffer = np.frombuffer(msg.data, dtype=np.uint8)
    need = step * (height - 1) + row_bytes
    if len(buffer) < need:
        raise ImageDecodeError(
            f"data has {len(buffer)} bytes, {need} needed for {width}x{height} "
            f"{encoding} with step {step} (truncated?)"
        )
    order = ">" if msg.is_bigendian and itemsize > 1 else "<"
    rows = buffer
    if len(rows) < step * height:  # padding of the last row may be left out: pad a copy
        rows = np.concatenate([rows[:need], np.zeros(step * height - need, np.uint8)])
    rows = rows[: step * height]
    pixels = rows.reshape(height, step)[:, :row_bytes].view(np.dtype(order + fmt.dtype))
    pixels = pixels.reshape(height, width, fmt.channels)
    pixels = pixels.astype(np.dtype(fmt.dtype).newbyteorder("="), copy=order == ">")
    return pixels[:, :, 0] if fmt.channels == 1 else pixels


def decode_rgb(msg) -> np.ndarray:
    """Any colour Image -> (H, W, 3) uint8 RGB."""
    img = decode(msg)
    enc = str(msg.encoding)
    if enc not in COLOR_ENCODINGS:
        raise ImageDecodeError(
            f"expected a colour image ({', '.join(COLOR_ENCODINGS)}), got '{enc}'"
        )
    if enc == "mono8":
        return np.repeat(img[:, :, None], 3, axis=2)
    if enc.startswith("bgr"):
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, :3])


def decode_depth_m(msg) -> np.ndarray:
    """Depth Image -> (H, W) float32 metres; invalid pixels (0 in 16UC1, NaN/inf/<=0 in 32FC1) are
    NaN.

    REP 118: 32FC1 is metres, 16UC1 is millimetres.
    """
    enc = str(msg.encoding)
    if enc not in DEPTH_ENCODINGS:
        raise ImageDecodeError(
            f"expected a depth image ({', '.join(DEPTH_ENCODINGS)}), got '{enc}'"
        )
    raw = decode(msg)
    depth = raw.astype(np.float32) * (1e-3 if enc != "32FC1" else 1.0)
    depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth


def encode(image: np.ndarray, encoding: str, header=None):
    """(H, W[, C]) array -> sensor_msgs/Image in `encoding` (the array must already match it)."""
    from sensor_msgs.msg import Image  # message type only; no rclpy needed

    fmt = ENCODINGS.get(encoding)
    if fmt is None:
        raise ValueError(f"unsupported encoding '{encoding}' (supported: {', '.join(ENCODINGS)})")
    arr = np.asarray(image)
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    if arr.ndim not in (2, 3) or channels != fmt.channels or arr.dtype != np.dtype(fmt.dtype):
        raise ValueError(
            f"array of shape {arr.shape} and dtype {arr.dtype} does not fit {encoding} "
            f"({fmt.channels} channel(s) of {np.dtype(fmt.dtype)})"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"cannot encode a zero-size image {arr.shape}")
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1] * fmt.channels * arr.dtype.itemsize)
    data = array.array("B")
    data.frombytes(
        np.ascontiguousarray(arr, dtype=np.dtype(fmt.dtype).newbyteorder("<")).tobytes()
    )
    msg.data = data
    return msg
