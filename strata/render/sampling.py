"""Texture sampling as a GPU samples: LINEAR filtering, CLAMP_TO_EDGE, no mipmaps (thesis §4.4, §4.6).

For a w×h image at texture coordinate (u, v) (origin at the top-left texel's corner), the continuous texel
position is x = u w − ½, y = v h − ½, clamped to [0, w − 1] × [0, h − 1], and the value is the bilinear blend
of the four texels around it. A dynamic-texture channel stored at 1/f of the texture's W×H (w_c = ⌈W/f⌉) is
sampled at (u W/(f w_c), v H/(f h_c)), which puts its texel centres where the box filter put them.

A dynamic texture at coefficients y is t_c = Σ_p y_p · plane_{c,p}(uv) per channel (the mean with y_0 = 1, then
the basis), then YUV → RGB (:func:`dynamic_colour`).

Shared by the CPU reference renderer, the displacement ray caster and VDTM (numba kernels, which inline
:func:`texel_position`), and by the GPU techniques (:func:`channel_uv_scale`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from strata.core.colour import yuv_to_rgb
from strata.model.dynamic_model import DynamicModel, channel_planes


@njit(cache=True, inline="always")
def texel_position(t: float, size: int) -> tuple[int, int, float]:
    x = min(max(t * size - 0.5, 0.0), size - 1.0)
    i0 = min(math.floor(x), max(size - 2, 0))
    return i0, min(i0 + 1, size - 1), x - i0


@njit(cache=True, parallel=True)
def sample_bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (n, C) of an h×w×C image at texture coordinates (n, 2), clamped to the edge."""
    h, w, c = image.shape
    out = np.empty((len(uv), c), dtype=np.float32)
    for n in prange(len(uv)):
        x0, x1, fx = texel_position(uv[n, 0], w)
        y0, y1, fy = texel_position(uv[n, 1], h)
        for k in range(c):
            top = image[y0, x0, k] * (1 - fx) + image[y0, x1, k] * fx
            bottom = image[y1, x0, k] * (1 - fx) + image[y1, x1, k] * fx
            out[n, k] = top * (1 - fy) + bottom * fy
    return out


@njit(cache=True, parallel=True)
def blend_planes(planes: np.ndarray, uv: np.ndarray, scale: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_p weights[n, p] · planes[p](uv[n] · scale), each plane (P, h, w) sampled bilinearly: values (n,)."""
    count, h, w = planes.shape
    out = np.empty(len(uv), dtype=np.float32)
    for n in prange(len(uv)):
        x0, x1, fx = texel_position(uv[n, 0] * scale[0], w)
        y0, y1, fy = texel_position(uv[n, 1] * scale[1], h)
        acc = 0.0
        for p in range(count):
            top = planes[p, y0, x0] * (1 - fx) + planes[p, y0, x1] * fx
            bottom = planes[p, y1, x0] * (1 - fx) + planes[p, y1, x1] * fx
            acc += weights[n, p] * (top * (1 - fy) + bottom * fy)
        out[n] = acc
    return out


def channel_uv_scale(model: DynamicModel, channel: int) -> np.ndarray:
    """(W/(f w_c), H/(f h_c)): texture coordinates → the channel's own, so its texel centres fall where the box
    filter put them."""
    h, w = model.texture.size
    ch = model.texture.channels[channel]
    return np.array([w / (ch.factor * ch.mean.shape[1]), h / (ch.factor * ch.mean.shape[0])], dtype=np.float32)


def dynamic_colour(model: DynamicModel, uv: np.ndarray, coeff: np.ndarray) -> np.ndarray:
    """Linear RGB (n, 3) float32 of ``model``'s dynamic texture at texture coordinates ``uv`` (n, 2), each with
    its coefficients ``coeff`` (n, k_Y + k_U + k_V)."""
    uv = np.ascontiguousarray(uv, np.float32)
    yuv = np.empty((len(uv), 3), dtype=np.float32)
    start = 0
    for c, planes in enumerate(channel_planes(model.texture)):
        k = len(planes) - 1
        weights = np.concatenate([np.ones((len(uv), 1), np.float32), coeff[:, start:start + k]], axis=1)
        yuv[:, c] = blend_planes(planes, uv, channel_uv_scale(model, c), np.ascontiguousarray(weights, np.float32))
        start += k
    return yuv_to_rgb(yuv).astype(np.float32)
