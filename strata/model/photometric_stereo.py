"""Photometric stereo: per-pixel normals and albedo from one fixed camera and m known distant lights (thesis §6.2).

**Frame.** Everything here is in the fixed camera's *surface frame* (``docs/conventions.md``, "Lights"): x right,
y up, z toward the camera; a camera-frame light l_c is ``(l_x, −l_y, −l_z)`` here
(:data:`strata.model.image_plane.SURFACE_FROM_CAMERA`). Arrays are indexed (row, column) with row 0 at the top of
the image, so a normal with n_y > 0 faces the top of the image. Lights are unit directions from the surface
toward the light, shape (m, 3).

**Model** (Woodham 1980). A Lambertian pixel lit by light j is ``I_j = ρ max(n · l_j, 0)``: with ``g = ρ n`` and
the lights stacked in L (m × 3), the lit observations satisfy ``I = L g``. Three non-coplanar lights determine g;
with more, g is a (weighted) least-squares solution of the 3 × 3 normal equations

    (Lᵀ W L) g = Lᵀ W I,        n = g / |g|,

W = diag(w_j) per pixel. Every pixel is solved at once: ``Lᵀ W L`` is the pixel's weights times the m outer
products ``l_j l_jᵀ`` (one (P, m) × (m, 6) product: their distinct entries), inverted in closed form, chunked over
pixels (:data:`CHUNK`); no loop per pixel.

**Luminance, then colour.** The normal is fitted to the luminance Y = 0.2126 R + 0.7152 G + 0.0722 B of linear RGB
(BT.709 luma; one solve, and the channels of one surface share its normal): fitting each channel and averaging
the three normals costs three solves and weights a dark channel's noise as much as a bright one's. Each channel's
albedo is then the weighted least-squares scale of the fitted shading s_j = n · l_j: ``ρ_c = Σ w_j I_jc s_j /
Σ w_j s_j²``, with the weights of the normal's fit (so an observation rejected for the normal is rejected for the
colour too). Images must be in linear light (decode sRGB first: :func:`strata.core.colour.srgb_to_linear`).

**Lit observations.** An observation is *lit* when ``I_j > shadow · max_k I_k`` (the pixel's brightest). A
pixel with fewer than ``min_lit`` (3) lit observations is invalid, as is one whose normal does not face the
camera (n_z ≤ 0), whose (weighted) lights do not determine g, or which lies outside ``mask``. Invalid pixels get
n = (0, 0, 1) and ρ = 0; :attr:`NormalEstimate.valid` says which.

**L2** (:func:`l2_normals`): the baseline, W = I over all m lights (Woodham's least squares). Cast and attached
shadows (I too dark) and highlights (I too bright) pull g toward or away from those lights.

**Robust** (:func:`robust_normals`): shadowed observations (not lit) get weight 0, then one of

- ``"trimmed"``: rank-based: per pixel, drop the darkest ``trim[0]`` and the brightest ``trim[1]`` fraction of
  the m observations (never leaving fewer than 3 lit ones), least squares on the rest;
- ``"l1"`` (the default): minimize Σ_j |I_j − l_j · g| over the lit observations, the L1 regression that
  sparse-error photometric stereo (Ikehata et al. 2012) relaxes to: shadows and highlights are a few large
  residuals, which L1 leaves unexplained instead of spreading them over the normal. Solved by iteratively
  reweighted least squares, ``w_j = 1 / max(|r_j|, ε)`` with ε = 10⁻⁴ × the pixel's median observation,
  ``iterations`` times (30), started from ``"trimmed"`` with trim = (0, ½) (the brightest half dropped);
- ``"cauchy"`` / ``"tukey"``: the same iteration and start, with M-estimator weights on residuals scaled by the
  pixel's robust spread σ = 1.4826 · median |r| (``w = 1 / (1 + (r / 2.385σ)²)``; Tukey's biweight
  ``w = (1 − (r / 4.685σ)²)²`` for |r| < 4.685σ, else 0).

**Measured** on SynthRTI Single/Object1 (eight materials, fitted on ``Dome``'s 49 lights, mean angular error in
degrees against its ground-truth ``normals.png`` over all 320 × 320 pixels), with
``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/photometric_stereo.py``:

    material     1     2     3     4     5     6     7     8
    L2          0.63  2.39  1.70  6.62  9.96 12.57  8.52  1.97
    l1          0.38  0.23  0.42  3.77  2.26  6.81  4.50  0.83   (40–90 % below L2)
    trimmed     0.97  0.19  0.20  3.01  2.03  7.29  4.77  0.59
    cauchy      0.33  0.41  0.79  5.50  4.06 10.48  7.82  1.10
    tukey       0.39  0.29  0.60  5.06  3.39  9.39  7.76  0.92

(fits of 0.3 s for L2, 0.4 s trimmed, 2.7 s l1, 5.3–5.9 s cauchy / tukey — a median per pixel per iteration —
for the 320 × 320 × 49 stack, one core of a shared machine).
L1 is the only one at least 30 % below L2 on every material, so it is the default; ``"trimmed"`` is better on
five materials but 54 % worse than L2 on the matte one (material 1), where dropping the brightest half throws away
the well-exposed top lights. Even there L2 is not the best one can do: the lowest ring (l_z = 0.17) is about 30 %
brighter than Lambert's law predicts from the others, which L1 and the M-estimators treat as outliers, and L2's
error grows from 0.25° in the centre to 0.84° in the corners, tilted toward the centre (so the matte material is
not quite Lambertian under this camera either); L1's stays at 0.27–0.52° (0.37° in the centre). What is left
on the glossy materials (4, 6, 7) is a radial bias: the estimate tilts toward the image's corners (by 2.5–4.5°
there, about 1° in the centre on 4 and 7), because SynthRTI's camera is not orthographic: a corner's highlight
sits off the zenith and covers many lights on one side, more than a robust fit can refuse.

**Normal maps as 16-bit PNG** (:func:`write_normal_png`, :func:`read_normal_png`): RGB = round((n + 1) / 2 ·
65535) of the surface-frame normal (x right, y up, z toward the camera), row 0 the image's top, the convention of
RTI tools (RTIBuilder/relight, OpenLIME) and the one SynthRTI's ``normals.png`` uses, found from the data: its
channels decode to unit vectors within 1.6 %, and L2 normals of the matte material 1 correlate with its red and
green channels at +0.65 and +0.60 as read (+0.05 and +0.04 with the rows flipped, −0.60 for green negated; mean
error 0.63° as read, 1.17° with y negated), so green is y up and row 0 the top: no flip on reading. Invalid pixels
are written black (0, 0, 0), which decodes to (−1, −1, −1), not a unit vector, and reads back as invalid.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from strata.core.errors import InputError
from strata.model.reflectance_fit import LUMA, check_lights

CHUNK = 16384  # pixels solved together: a few (CHUNK, m) float64 arrays, ~6 MB each at m = 49
ROBUST_METHODS = ("l1", "trimmed", "cauchy", "tukey")
DEFAULT_METHOD = "l1"
DEFAULT_TRIM = (0.0, 0.5)
IRLS_ITERATIONS = 30
L1_EPSILON = 1e-4  # IRLS floor on |r|, relative to the pixel's median observation
CAUCHY_C = 2.385
TUKEY_C = 4.685
MAD_TO_SIGMA = 1.4826
MIN_LIT = 3
SHADOW = 0.005  # an observation at most this fraction of the pixel's brightest is in shadow
COPLANAR = 1e-3  # smallest / largest singular value of the light matrix below which the lights are coplanar
PNG_MAX = 65535
UNIT_READ_TOLERANCE = 0.1  # a decoded normal this far from unit length (e.g. a black background) is invalid


@dataclass(frozen=True)
class NormalEstimate:
    """Photometric stereo's result: unit ``normals`` (H, W, 3) float32 in the surface frame, ``albedo`` (H, W, C)
    float32 (C the images' channels), ``valid`` (H, W) bool, and ``lit`` (H, W) the lit observations per pixel."""

    normals: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray
    lit: np.ndarray


def l2_normals(images: np.ndarray, lights: np.ndarray, *, mask: np.ndarray | None = None, shadow: float = SHADOW,
               min_lit: int = MIN_LIT) -> NormalEstimate:
    """Woodham's least-squares normals from images (m, H, W[, C]) in linear light under unit surface-frame lights
    (m, 3), using every light; ``shadow`` and ``min_lit`` only decide validity (module docstring)."""
    return _estimate(images, lights, "l2", mask, shadow, min_lit, DEFAULT_TRIM, IRLS_ITERATIONS)


def robust_normals(images: np.ndarray, lights: np.ndarray, *, method: str = DEFAULT_METHOD,
                   mask: np.ndarray | None = None, shadow: float = SHADOW, min_lit: int = MIN_LIT,
                   trim: tuple[float, float] = DEFAULT_TRIM, iterations: int = IRLS_ITERATIONS) -> NormalEstimate:
    """Normals robust to shadows and highlights: ``method`` one of :data:`ROBUST_METHODS` (module docstring);
    ``trim`` (darkest, brightest fractions) is ``"trimmed"``'s, ``iterations`` the IRLS methods'."""
    if method not in ROBUST_METHODS:
        raise InputError("photometric stereo", "method", f"expected one of {', '.join(ROBUST_METHODS)}, got "
                         f"{method!r}")
    lo, hi = (float(t) for t in trim)
    if not (0.0 <= lo and 0.0 <= hi and lo + hi < 1.0):
        raise InputError("photometric stereo", "trim", f"expected two fractions ≥ 0 with a sum below 1, got {trim}")
    if int(iterations) < 1:
        raise InputError("photometric stereo", "iterations", f"expected at least 1, got {iterations}")
    return _estimate(images, lights, method, mask, shadow, min_lit, (lo, hi), int(iterations))


def luminance(images: np.ndarray) -> np.ndarray:
    """BT.709 luma (…, H, W) of linear RGB (…, H, W, 3); a single channel (…, H, W, 1) as it is."""
    images = np.asarray(images)
    if images.shape[-1] == 1:
        return images[..., 0].astype(np.float32)
    return (images.astype(np.float32) @ LUMA.astype(np.float32)).astype(np.float32)


def angular_error(normals: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Angle in degrees between two normal maps (…, 3), each normalized first (float64)."""
    a = np.asarray(normals, np.float64)
    b = np.asarray(reference, np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-300)
    # atan2 of |a × b| and a · b: accurate at small angles, where arccos(a · b) loses half its digits
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def check_photometric_inputs(images: np.ndarray, lights: np.ndarray, mask: np.ndarray | None = None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(images as (m, H, W, C), lights float64 (m, 3), mask (H, W) bool) or :class:`InputError` naming the field."""
    stack = np.asarray(images)
    if stack.ndim == 3:
        stack = stack[..., None]
    if stack.ndim != 4 or stack.shape[3] not in (1, 3):
        raise InputError("images", "shape", f"expected (m, H, W) or (m, H, W, 3) images, got {np.shape(images)}")
    if not (np.issubdtype(stack.dtype, np.floating) or np.issubdtype(stack.dtype, np.integer)):
        raise InputError("images", "dtype", f"expected numbers, got {stack.dtype}")
    if stack.shape[1] == 0 or stack.shape[2] == 0:
        raise InputError("images", "shape", f"the images are empty: {np.shape(images)}")
    if np.issubdtype(stack.dtype, np.floating) and not np.isfinite(stack).all():
        first = np.argwhere(~np.isfinite(stack))[0]
        raise InputError("images", f"image {first[0]}", f"non-finite value at row {first[1]}, column {first[2]}")
    arr = np.asarray(lights, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError("lights", "shape", f"expected (m, 3) light directions, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError("lights", f"light {np.flatnonzero(~np.isfinite(arr).all(axis=1))[0]}", "non-finite direction")
    arr = check_lights(arr)
    if len(arr) != len(stack):
        raise InputError("lights", "count", f"{len(arr)} lights for {len(stack)} images")
    if len(arr) < 3:
        raise InputError("lights", "count", f"{len(arr)} lights cannot determine a normal: need at least 3")
    s = np.linalg.svd(arr, compute_uv=False)
    if s[2] < COPLANAR * s[0]:
        raise InputError("lights", "directions", "the lights are coplanar (all in one plane through the surface "
                         "point), so they cannot determine a normal: need 3 in general position")
    h, w = stack.shape[1:3]
    if mask is None:
        keep = np.ones((h, w), bool)
    else:
        keep = np.asarray(mask)
        if keep.shape != (h, w):
            raise InputError("mask", "shape", f"expected ({h}, {w}) like the images, got {keep.shape}")
        keep = keep.astype(bool)
    return stack, arr, keep


def _estimate(images, lights, method, mask, shadow, min_lit, trim, iterations) -> NormalEstimate:
    stack, lights, keep = check_photometric_inputs(images, lights, mask)
    if not (0.0 <= float(shadow) < 1.0):
        raise InputError("photometric stereo", "shadow", f"expected a fraction in [0, 1), got {shadow}")
    if int(min_lit) < 3:
        raise InputError("photometric stereo", "min_lit", f"expected at least 3, got {min_lit}")
    m, h, w, c = stack.shape
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    outer = np.stack([lights[:, i] * lights[:, j] for i, j in pairs], axis=1)  # (m, 6): the distinct l lᵀ terms
    normals = np.zeros((h * w, 3), np.float32)
    normals[:, 2] = 1.0
    albedo = np.zeros((h * w, c), np.float32)
    valid = np.zeros(h * w, bool)
    lit_count = np.zeros(h * w, np.int32)
    flat = stack.reshape(m, h * w, c)
    where = np.flatnonzero(keep.ravel())
    for start in range(0, where.size, CHUNK):
        idx = where[start:start + CHUNK]
        colour = np.moveaxis(flat[:, idx].astype(np.float64), 0, 1)  # (P, m, C)
        y = colour[..., 0] if c == 1 else colour @ LUMA
        lit = y > float(shadow) * y.max(axis=1, keepdims=True)
        g, weights, ok = _solve_pixels(y, lit, lights, outer, method, trim, iterations)
        rho = np.linalg.norm(g, axis=1)
        n = g / np.where(rho > 0, rho, 1.0)[:, None]
        good = ok & (lit.sum(axis=1) >= int(min_lit)) & (rho > 0) & np.isfinite(rho) & (n[:, 2] > 0)
        shading = n @ np.ascontiguousarray(lights.T)
        den = np.einsum("pm,pm->p", weights, shading * shading)
        num = np.einsum("pm,pmc->pc", weights * shading, colour)
        alb = num / np.where(den > 0, den, 1.0)[:, None]
        good &= den > 0
        normals[idx[good]] = n[good]
        albedo[idx[good]] = alb[good]
        valid[idx] = good
        lit_count[idx] = lit.sum(axis=1)
    return NormalEstimate(normals.reshape(h, w, 3), albedo.reshape(h, w, c), valid.reshape(h, w),
                          lit_count.reshape(h, w))


def _weighted_solve(weights: np.ndarray, y: np.ndarray, lights: np.ndarray, outer: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """g (P, 3) of the weighted normal equations per pixel (closed-form symmetric 3 × 3 inverse), and whether each
    system was well-determined (det > 10⁻⁹ trace³; the others get a tiny ridge so that g stays finite)."""
    a00, a01, a02, a11, a12, a22 = (weights @ outer).T
    b0, b1, b2 = ((weights * y) @ lights).T
    trace = a00 + a11 + a22
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    ok = a00 * c00 + a01 * c01 + a02 * c02 > 1e-9 * np.maximum(trace, 1e-300) ** 3
    ridge = 1e-12 * np.maximum(trace, 1e-300)
    a00, a11, a22 = a00 + ridge, a11 + ridge, a22 + ridge
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / np.where(det > 0, det, 1.0)
    g = np.stack([c00 * b0 + c01 * b1 + c02 * b2, c01 * b0 + c11 * b1 + c12 * b2, c02 * b0 + c12 * b1 + c22 * b2],
                 axis=1) * inv[:, None]
    return g, ok & (det > 0)


def _trim_weights(y: np.ndarray, lit: np.ndarray, trim: tuple[float, float]) -> np.ndarray:
    """0/1 weights: lit, not among the darkest trim[0]·m nor the brightest trim[1]·m observations, never dropping
    so many that fewer than 3 lit ones remain."""
    m = y.shape[1]
    rank = np.argsort(np.argsort(y, axis=1, kind="stable"), axis=1, kind="stable")  # 0 = darkest
    n_lit = lit.sum(axis=1, keepdims=True)
    top = np.clip(np.minimum(round(trim[1] * m), n_lit - 3), 0, None)
    bottom_lit = m - n_lit  # unlit observations are the darkest ranks
    low = np.clip(np.minimum(round(trim[0] * m), n_lit - 3 - top), 0, None)
    return (lit & (rank >= bottom_lit + low) & (rank < m - top)).astype(np.float64)


def _solve_pixels(y, lit, lights, outer, method, trim, iterations):
    """Per-pixel g, the final weights (P, m) and a well-determined flag, for ``method``."""
    if method == "l2":
        ones = np.ones_like(y)
        g, ok = _weighted_solve(ones, y, lights, outer)
        return g, ones, ok
    weights = _trim_weights(y, lit, trim)
    g, ok = _weighted_solve(weights, y, lights, outer)
    if method == "trimmed":
        return g, weights, ok
    litf = lit.astype(np.float64)
    lights_t = np.ascontiguousarray(lights.T)  # (3, m): g @ lights_t is 4× faster than g @ lights.T
    floor = L1_EPSILON * np.median(y, axis=1, keepdims=True) + 1e-12
    for _ in range(iterations):
        r = y - g @ lights_t
        if method == "l1":
            weights = litf / np.maximum(np.abs(r), floor)
        else:
            if lit.all():
                sigma = MAD_TO_SIGMA * np.median(np.abs(r), axis=1, keepdims=True)
            else:
                sigma = MAD_TO_SIGMA * np.nanmedian(np.where(lit, np.abs(r), np.nan), axis=1, keepdims=True)
            u = r / np.maximum(sigma, floor)
            if method == "cauchy":
                weights = litf / (1.0 + (u / CAUCHY_C) ** 2)
            else:
                v = u / TUKEY_C
                weights = litf * np.where(np.abs(v) < 1.0, (1.0 - v * v) ** 2, 0.0)
        g_new, ok_new = _weighted_solve(weights, y, lights, outer)
        g = np.where(ok_new[:, None], g_new, g)  # a pixel whose reweighted system degenerates keeps its last g
        ok = ok | ok_new
    if method == "l1":  # weights for the albedo: the L1 weights' scale is arbitrary, their ratios matter
        weights = weights / np.maximum(weights.max(axis=1, keepdims=True), 1e-300)
    return g, weights, ok


def normals_to_png16(normals: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """uint16 RGB (H, W, 3) = round((n + 1) / 2 · 65535) of surface-frame normals (H, W, 3); invalid pixels 0."""
    n = np.asarray(normals, np.float64)
    if n.ndim != 3 or n.shape[2] != 3:
        raise InputError("normals", "shape", f"expected (H, W, 3) normals, got {n.shape}")
    if not np.isfinite(n).all():
        raise InputError("normals", "values", "non-finite normal")
    out = np.round((np.clip(n, -1.0, 1.0) + 1.0) * 0.5 * PNG_MAX).astype(np.uint16)
    if valid is not None:
        valid = np.asarray(valid, bool)
        if valid.shape != n.shape[:2]:
            raise InputError("valid", "shape", f"expected {n.shape[:2]} like the normals, got {valid.shape}")
        out[~valid] = 0
    return out


def write_normal_png(path: str | os.PathLike, normals: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write a normal map as a 16-bit RGB PNG (module docstring); invalid pixels black."""
    pixels = normals_to_png16(normals, valid)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(pixels[..., ::-1]))  # OpenCV writes BGR
    if not ok:
        raise InputError(path, "normals", "could not encode the PNG")
    Path(path).write_bytes(data.tobytes())


def read_normal_png(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """A normal map PNG (16-bit or 8-bit RGB) as (normals (H, W, 3) float32, valid (H, W) bool): n = 2 v / v_max
    − 1 exactly as stored (not renormalized, so a 16-bit round trip is exact to 1/65535); valid where that is a
    unit vector to within 0.1 (a black background is not)."""
    path = Path(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise InputError(path, "normals", f"unreadable ({exc.strerror or exc})") from None
    pixels = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if pixels is None:
        raise InputError(path, "normals", "not a readable image")
    if pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        channels = pixels.shape[2] if pixels.ndim == 3 else 1
        raise InputError(path, "normals", f"expected an RGB normal map, got {channels} channel(s)")
    if pixels.dtype == np.uint16:
        top = PNG_MAX
    elif pixels.dtype == np.uint8:
        top = 255
    else:
        raise InputError(path, "normals", f"expected 8- or 16-bit channels, got {pixels.dtype}")
    n = pixels[..., 2::-1].astype(np.float64) * (2.0 / top) - 1.0  # BGR(A) → RGB
    valid = np.abs(np.linalg.norm(n, axis=2) - 1.0) <= UNIT_READ_TOLERANCE
    return n.astype(np.float32), valid
