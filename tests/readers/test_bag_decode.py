"""ROS image messages → the common frame form (encodings the bag fixture does not carry)."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from jaxrisk.readers.rosbag import _decode, header_stamp


def _image(encoding, pixels, bigendian=False, pad=0):
    h, w = pixels.shape[:2]
    raw = pixels.astype(pixels.dtype.newbyteorder(">" if bigendian else "<")).tobytes()
    row = len(raw) // h
    rows = [raw[i * row : (i + 1) * row] + b"\0" * pad for i in range(h)]  # step > width
    data = np.frombuffer(b"".join(rows), np.uint8)
    return SimpleNamespace(
        encoding=encoding, height=h, width=w, step=row + pad, is_bigendian=int(bigendian), data=data
    )


def test_colour_encodings_become_rgb():
    rgb = np.random.default_rng(0).integers(0, 256, (3, 4, 3), dtype=np.uint8)
    np.testing.assert_array_equal(_decode(_image("rgb8", rgb, pad=2), False, "x"), rgb)
    np.testing.assert_array_equal(_decode(_image("bgr8", rgb[..., ::-1].copy()), False, "x"), rgb)
    rgba = np.concatenate([rgb, np.full((3, 4, 1), 7, np.uint8)], -1)
    np.testing.assert_array_equal(_decode(_image("rgba8", rgba), False, "x"), rgb)
    grey = _decode(_image("mono8", rgb[..., 0].copy()), False, "x")
    assert grey.shape == (3, 4, 3) and (grey[..., 1] == rgb[..., 0]).all()
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    msg = SimpleNamespace(format="png", data=png.ravel())
    np.testing.assert_array_equal(_decode(msg, False, "x"), rgb)


def test_depth_encodings_become_metres_with_nan():
    mm = np.array([[0, 1500], [65535, 250]], np.uint16)
    for big in (False, True):
        got = _decode(_image("16UC1", mm, bigendian=big), True, "x")
        np.testing.assert_allclose(got, [[np.nan, 1.5], [65.535, 0.25]], rtol=1e-6)
    m = np.array([[np.nan, 1.25], [np.inf, -1.0]], np.float32)
    np.testing.assert_allclose(
        _decode(_image("32FC1", m), True, "x"), [[np.nan, 1.25], [np.nan, np.nan]]
    )
    with pytest.raises(ValueError, match="depth must be 32FC1 or 16UC1"):
        _decode(_image("rgb8", np.zeros((2, 2, 3), np.uint8)), True, "x")
    with pytest.raises(ValueError, match="encoding 'yuv422' is not supported"):
        _decode(_image("yuv422", np.zeros((2, 2), np.uint16)), False, "x")


def test_header_stamp_little_and_big_endian():
    import struct

    le = b"\x00\x01\x00\x00" + struct.pack("<iI", 12, 500_000_000)
    be = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 500_000_000)
    assert header_stamp(le, 0) == header_stamp(be, 0) == 12.5
    assert header_stamp(b"\x00\x01\x00\x00" + struct.pack("<iI", 0, 0), 3_000_000_000) == 3.0
