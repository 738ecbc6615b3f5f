"""The Image <-> numpy codec: round trips, row padding, byte order, and clear rejections."""

import numpy as np
import pytest
from sensor_msgs.msg import Image

from ocmpc_core import image_codec
from ocmpc_core.image_codec import ImageDecodeError

RNG = np.random.default_rng(0)


@pytest.mark.parametrize(
    "encoding, array",
    [
        ("rgb8", RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)),
        ("bgr8", RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)),
        ("mono8", RNG.integers(0, 256, (5, 7), dtype=np.uint8)),
        ("16UC1", RNG.integers(0, 65536, (5, 7), dtype=np.uint16)),
        ("32FC1", RNG.random((5, 7), dtype=np.float32)),
    ],
)
def test_round_trip(encoding, array):
    msg = image_codec.encode(array, encoding)
    assert (msg.height, msg.width, msg.encoding) == (5, 7, encoding)
    np.testing.assert_array_equal(image_codec.decode(msg), array)


def _raw(encoding, height, width, step, data, bigendian=False):
    return Image(
        height=height,
        width=width,
        encoding=encoding,
        step=step,
        data=data,
        is_bigendian=int(bigendian),
    )


def test_row_padding_is_skipped():
    img = np.arange(3 * 4 * 3, dtype=np.uint8).reshape(3, 4, 3)
    padded = np.zeros((3, 16), np.uint8)
    padded[:, :12] = img.reshape(3, 12)
    np.testing.assert_array_equal(
        image_codec.decode(_raw("rgb8", 3, 4, 16, padded.tobytes())), img
    )
    # Padding after the last row may be left out by some drivers.
    np.testing.assert_array_equal(
        image_codec.decode(_raw("rgb8", 3, 4, 16, padded.tobytes()[:-4])), img
    )


@pytest.mark.parametrize("encoding, dtype", [("16UC1", ">u2"), ("32FC1", ">f4")])
def test_big_endian(encoding, dtype):
    values = np.array([[1, 258], [513, 1000]]).astype(dtype)
    out = image_codec.decode(
        _raw(encoding, 2, 2, 2 * values.itemsize, values.tobytes(), bigendian=True)
    )
    np.testing.assert_array_equal(out, values.astype(dtype.replace(">", "=")))
    assert out.dtype.isnative


def test_bgr_and_mono_become_rgb():
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 0] = 255  # blue
    rgb = image_codec.decode_rgb(image_codec.encode(bgr, "bgr8"))
    assert rgb[0, 0].tolist() == [0, 0, 255]
    mono = image_codec.decode_rgb(image_codec.encode(np.full((2, 2), 7, np.uint8), "mono8"))
    assert mono.shape == (2, 2, 3) and (mono == 7).all()


def test_depth_in_metres_with_invalid_pixels_nan():
    mm = np.array([[0, 1500]], np.uint16)
    np.testing.assert_allclose(
        image_codec.decode_depth_m(image_codec.encode(mm, "16UC1")), [[np.nan, 1.5]]
    )
    m = np.array([[np.nan, np.inf, 0.0, -1.0, 0.75]], np.float32)
    out = image_codec.decode_depth_m(image_codec.encode(m, "32FC1"))
    assert np.isnan(out[0, :4]).all() and out[0, 4] == pytest.approx(0.75)


@pytest.mark.parametrize(
    "msg, reason",
    [
        (_raw("yuv422", 2, 2, 4, bytes(8)), "unsupported encoding 'yuv422'"),
        (_raw("rgb8", 0, 2, 6, b""), "zero-size"),
        (_raw("rgb8", 2, 2, 5, bytes(10)), "step 5 is smaller"),
        (_raw("rgb8", 2, 2, 6, bytes(7)), "truncated"),
        (_raw("32FC1", 2, 2, 9, bytes(18)), "not a multiple"),
    ],
)
def test_malformed_images_are_rejected_with_the_reason(msg, reason):
    with pytest.raises(ImageDecodeError, match=reason):
        image_codec.decode(msg)


def test_wrong_kind_of_image_is_named():
    with pytest.raises(ImageDecodeError, match="expected a depth image"):
        image_codec.decode_depth_m(image_codec.encode(np.zeros((2, 2, 3), np.uint8), "rgb8"))
    with pytest.raises(ImageDecodeError, match="expected a colour image"):
        image_codec.decode_rgb(image_codec.encode(np.zeros((2, 2), np.float32), "32FC1"))
    with pytest.raises(ValueError, match="does not fit rgb8"):
        image_codec.encode(np.zeros((2, 2), np.uint8), "rgb8")
