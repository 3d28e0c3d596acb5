"""sRGB transfer function and BT.709 linear YUV: exact round trips, grey has no chroma, primaries hit ±0.5."""

from __future__ import annotations

import numpy as np

from strata.core.colour import linear_to_srgb, rgb_to_yuv, srgb_to_linear, yuv_to_rgb


def test_srgb_round_trips_and_matches_the_standard():
    c = np.linspace(0.0, 1.0, 10001, dtype=np.float32)
    lin = srgb_to_linear(c)
    assert lin.dtype == np.float32 and lin.shape == c.shape
    assert np.max(np.abs(linear_to_srgb(lin) - c)) < 1e-6
    assert np.all(np.diff(lin) >= 0)
    # reference points of IEC 61966-2-1
    assert abs(srgb_to_linear(0.04045) - 0.04045 / 12.92) < 1e-9
    assert abs(srgb_to_linear(0.5) - 0.21404114) < 1e-6
    assert srgb_to_linear(1.0) == np.float32(1.0)
    # odd extension below zero keeps overshooting reconstructions invertible
    assert np.allclose(linear_to_srgb(-lin), -c, atol=1e-6)


def test_yuv_round_trips_and_grey_has_no_chroma():
    rng = np.random.default_rng(0)
    rgb = rng.uniform(-0.2, 1.2, size=(7, 5, 3)).astype(np.float32)
    yuv = rgb_to_yuv(rgb)
    assert yuv.dtype == np.float32 and yuv.shape == rgb.shape
    assert np.max(np.abs(yuv_to_rgb(yuv) - rgb)) < 1e-6
    assert np.max(np.abs(rgb_to_yuv(yuv_to_rgb(yuv)) - yuv)) < 1e-6
    grey = np.repeat(rng.uniform(0, 1, size=(100, 1)), 3, axis=1)
    g = rgb_to_yuv(grey)
    assert np.allclose(g[:, 0], grey[:, 0], atol=1e-7)
    assert np.max(np.abs(g[:, 1:])) < 1e-7


def test_bt709_weights_and_chroma_extremes():
    yuv = rgb_to_yuv(np.eye(3))  # rows: pure red, green, blue
    assert np.allclose(yuv[:, 0], [0.2126, 0.7152, 0.0722], atol=1e-7)
    assert abs(yuv[2, 1] - 0.5) < 1e-6 and abs(yuv[0, 2] - 0.5) < 1e-6  # blue → U = 0.5, red → V = 0.5
    assert abs(yuv[2, 2] - (-0.0722 / 1.5748)) < 1e-7
