"""Colour conversions for fitting: sRGB ↔ linear RGB ↔ linear YUV (thesis §4.3).

The dynamic texture is fitted per channel of a luma/chroma space (§4.3), here in linear light:

* sRGB transfer function (IEC 61966-2-1), per component c ∈ [0, 1] of the encoded value and l of the linear
  one: l = c / 12.92 for c ≤ 0.04045, else ((c + 0.055) / 1.055)^2.4; and back c = 12.92 l for
  l ≤ 0.0031308, else 1.055 l^(1/2.4) − 0.055. Values below 0 are mapped odd-symmetrically (f(−x) = −f(x)),
  so a reconstruction that overshoots slightly still round-trips; values above 1 follow the same formula.
* BT.709 luma and scaled colour differences of linear RGB:
  Y = 0.2126 R + 0.7152 G + 0.0722 B,  U = (B − Y) / 1.8556,  V = (R − Y) / 1.5748,
  a 3×3 matrix M; the inverse is M⁻¹ (R = Y + 1.5748 V, B = Y + 1.8556 U, G from the luma equation).
  Grey (R = G = B) has U = V = 0.

All functions take arrays of any shape whose last axis is 3 (the transfer functions take any shape), compute
in float64 and return float32.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

KR, KG, KB = 0.2126, 0.7152, 0.0722
U_SCALE = 2.0 * (1.0 - KB)  # 1.8556
V_SCALE = 2.0 * (1.0 - KR)  # 1.5748

# Rows: Y, U, V as functions of (R, G, B).
RGB_TO_YUV = np.array([
    [KR, KG, KB],
    [-KR / U_SCALE, -KG / U_SCALE, (1.0 - KB) / U_SCALE],
    [(1.0 - KR) / V_SCALE, -KG / V_SCALE, -KB / V_SCALE],
])
YUV_TO_RGB = np.linalg.inv(RGB_TO_YUV)


def srgb_to_linear(encoded: ArrayLike) -> np.ndarray:
    """Decode sRGB-encoded values (0..1 floats, any shape) to linear light, float32."""
    c = np.asarray(encoded, dtype=np.float64)
    a = np.abs(c)
    lin = np.where(a <= 0.04045, a / 12.92, ((a + 0.055) / 1.055) ** 2.4)
    return (np.sign(c) * lin).astype(np.float32)


def linear_to_srgb(linear: ArrayLike) -> np.ndarray:
    """Encode linear-light values (any shape) with the sRGB transfer function, float32 (not clipped)."""
    lin = np.asarray(linear, dtype=np.float64)
    a = np.abs(lin)
    enc = np.where(a <= 0.0031308, 12.92 * a, 1.055 * a ** (1.0 / 2.4) - 0.055)
    return (np.sign(lin) * enc).astype(np.float32)


def _apply(matrix: np.ndarray, values: ArrayLike) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ValueError(f"expected a last axis of 3 colour components, got shape {v.shape}")
    return (v @ matrix.T).astype(np.float32)


def rgb_to_yuv(rgb: ArrayLike) -> np.ndarray:
    """Linear RGB (…×3) → linear BT.709 YUV (…×3), float32."""
    return _apply(RGB_TO_YUV, rgb)


def yuv_to_rgb(yuv: ArrayLike) -> np.ndarray:
    """Linear BT.709 YUV (…×3) → linear RGB (…×3), float32; the exact inverse of :func:`rgb_to_yuv`."""
    return _apply(YUV_TO_RGB, yuv)


def linear_to_srgb8(linear: ArrayLike) -> np.ndarray:
    """Linear values → sRGB-encoded 8-bit pixels (clipped to [0, 1] first): what a PNG stores."""
    return np.round(255.0 * linear_to_srgb(np.clip(linear, 0.0, 1.0))).astype(np.uint8)
