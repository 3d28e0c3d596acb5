"""Textures whose bilinear look-ups reproduce given samples: the least-squares inverse of a renderer's texture
sampling (the relief route's appearance, issue 15; thesis §6.2, §4.6).

A renderer samples an h×w texture T at a texture coordinate (u, v) as a GPU does (LINEAR, CLAMP_TO_EDGE;
:mod:`strata.render.sampling`): x = clamp(u w − ½, 0, w − 1), i₀ = min(⌊x⌋, w − 2), f_x = x − i₀ (so
likewise y, j₀, f_y), and the value is the blend of the four texels around it,

    (A T)_p = (1−f_x)(1−f_y) T[j₀, i₀] + f_x (1−f_y) T[j₀, i₀+1]
            + (1−f_x) f_y T[j₀+1, i₀] + f_x f_y T[j₀+1, i₀+1].

Given the look-ups' coordinates (one row of the sparse n × hw matrix A per look-up) and the values I
wanted there, the texture is the minimiser of

    E(T) = ‖A T − I‖² + λ ‖T − T⁰‖²

with T⁰ a prior texture (the samples resampled some other way): where the look-ups pin the texels down, T
reproduces them as closely as bilinear blends can (an interpolating pre-filter of the look-ups, not a second
smoothing); a texel that no look-up touches, or a combination the look-ups cannot see, keeps T⁰'s value. λ > 0
makes the normal equations (AᵀA + λ I) T = Aᵀ I + λ T⁰ symmetric positive definite; AᵀA couples only texels
that share a look-up (each with its 8 neighbours at most), so one sparse LU factorisation (SuperLU) solves every
plane: every plane of a channel is a right-hand side of the same system.

**Moving a dynamic texture (:func:`refit_lookups`).** A dynamic texture's colour is linear in its planes,
t_c = Σ_p y_p plane_{c,p}(uv), so a texture whose planes are each fitted to read at new look-ups ``uv`` what the
original read at ``reference`` look-ups reads the same blend there for every coefficient vector y: the
coefficients (and their table) stay as they are. A channel stored at 1/f of the texture's W×H (h_c × w_c texels)
is looked up at (u W/(f w_c), v H/(f h_c)), as :mod:`strata.render.sampling` does.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from strata.core.errors import InputError
from strata.model.dynamic_model import DynamicModel, channel_planes

DEFAULT_REGULARISATION = 1e-2  # λ, relative to a look-up's total weight of 1


def bilinear_matrix(uv: np.ndarray, size: tuple[int, int]) -> sp.csr_matrix:
    """The n × (h w) matrix A of bilinear look-ups at texture coordinates ``uv`` (n, 2) in an h×w texture
    (``size`` = (h, w)), texels in row-major order: (A T)_p is what a renderer reads at ``uv[p]``."""
    h, w = size
    uv = np.asarray(uv, np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2 or not np.isfinite(uv).all():
        raise InputError("bilinear fit", "uv", f"expected finite (n, 2) texture coordinates, got shape {uv.shape}")

    def axis(t: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.clip(t * n - 0.5, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(x), max(n - 2, 0)).astype(np.int64)
        return i0, np.minimum(i0 + 1, n - 1), x - i0

    x0, x1, fx = axis(uv[:, 0], w)
    y0, y1, fy = axis(uv[:, 1], h)
    cols = np.stack([y0 * w + x0, y0 * w + x1, y1 * w + x0, y1 * w + x1], axis=1)
    vals = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    rows = np.repeat(np.arange(len(uv)), 4)
    return sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(len(uv), h * w))


def fit_bilinear_texture(uv: np.ndarray, samples: np.ndarray, prior: np.ndarray,
                         regularisation: float = DEFAULT_REGULARISATION) -> np.ndarray:
    """The planes T (h, w, P) float32 minimising ‖A T − I‖² + λ ‖T − T⁰‖² (module docstring): I = ``samples``
    (n, P), the values wanted at the n look-ups ``uv`` (n, 2), T⁰ = ``prior`` (h, w, P), λ = ``regularisation``."""
    prior = np.asarray(prior, np.float64)
    if prior.ndim != 3:
        raise InputError("bilinear fit", "prior", f"expected (h, w, P) planes, got shape {prior.shape}")
    h, w, planes = prior.shape
    samples = np.asarray(samples, np.float64)
    if samples.shape != (len(uv), planes):
        raise InputError("bilinear fit", "samples", f"expected shape {(len(uv), planes)}, got {samples.shape}")
    if not (regularisation > 0 and np.isfinite(regularisation)):
        raise InputError("bilinear fit", "regularisation", f"expected λ > 0, got {regularisation}")
    a = bilinear_matrix(uv, (h, w))
    system = splu((a.T @ a + regularisation * sp.identity(h * w)).tocsc(), permc_spec="MMD_AT_PLUS_A")
    solved = system.solve(a.T @ samples + regularisation * prior.reshape(h * w, planes))
    return solved.reshape(h, w, planes).astype(np.float32)


def refit_lookups(model: DynamicModel, reference: np.ndarray, uv: np.ndarray,
                  regularisation: float = DEFAULT_REGULARISATION) -> DynamicModel:
    """``model`` with each channel's planes fitted so that bilinear look-ups at ``uv`` (n, 2) read what look-ups
    at ``reference`` (n, 2) read in the original (module docstring); coefficients unchanged, the original planes
    the prior where no look-up reaches."""
    reference, uv = np.asarray(reference, np.float64), np.asarray(uv, np.float64)
    if reference.shape != uv.shape:
        raise InputError("bilinear fit", "uv", f"{len(uv)} look-ups for {len(reference)} reference look-ups")
    size_h, size_w = model.texture.size
    channels = []
    for ch, planes in zip(model.texture.channels, channel_planes(model.texture), strict=True):
        count, h, w = planes.shape
        scale = np.array([size_w / (ch.factor * w), size_h / (ch.factor * h)])
        stack = planes.reshape(count, h * w).T  # (h w, P)
        wanted = bilinear_matrix(reference * scale, (h, w)) @ stack
        fitted = fit_bilinear_texture(uv * scale, wanted, stack.reshape(h, w, count), regularisation)
        fitted = np.moveaxis(fitted, 2, 0)
        channels.append(replace(ch, mean=fitted[0], basis=fitted[1:]))
    return replace(model, texture=replace(model.texture, channels=tuple(channels)))
