"""Per-texel reflectance functions of the light direction: the PTM and hemispherical-harmonics baselines.

Given m images I_j (H×W×3, linear light) of a static object under distant lights of known unit direction
l_j = (l_u, l_v, l_z) (camera frame, z toward the camera, l_z > 0), each texel's value is fitted as a linear
combination of n basis functions b(l) of the light direction. The lights are shared by all texels, so with
the m×n design matrix A_jk = b_k(l_j) one pseudo-inverse A⁺ (n×m) gives every texel's least-squares
coefficients at once, c = A⁺ I (requires m ≥ n lights in general position). Relighting is I(l) = b(l) · c.

**PTM** (polynomial texture maps; Malzbender, Gelb & Wolters, SIGGRAPH 2001): the biquadratic in the light's
projection onto the image plane,

    L(l_u, l_v) = a0 l_u² + a1 l_v² + a2 l_u l_v + a3 l_u + a4 l_v + a5.

RGB-PTM fits one such polynomial per colour channel (18 coefficients per texel). LRGB-PTM fits it to the
luminance Y = 0.2126 R + 0.7152 G + 0.0722 B (BT.709 luma of linear RGB) and stores one colour ρ per texel,
I(l) = L(l) ρ, where ρ_c = Σ_j I_jc L̂_j / Σ_j L̂_j² minimizes the training error given the fitted L̂.

**HSH** (hemispherical harmonics; Gautron, Křivánek, Pattanaik & Bouatouch, EGSR 2004): the spherical-harmonic
construction with cos θ = l_z remapped from [0, 1] to the whole Legendre interval [−1, 1], which makes the basis
orthonormal on the upper hemisphere:

    H_l^m(θ, φ) = K_l^m P_l^|m|(2 cos θ − 1) · { √2 cos(mφ) (m > 0);  1 (m = 0);  √2 sin(|m|φ) (m < 0) },
    K_l^m = √((2l + 1)(l − |m|)! / (2π (l + |m|)!)),

with φ = atan2(l_v, l_u) and P_l^m the associated Legendre functions. Order N uses l = 0 … N − 1, N²
functions: 4 for order 2, 9 for order 3.

**Storage** (``nbytes``): each coefficient plane (one coefficient of one channel over all texels; for LRGB also
each colour channel of ρ) quantized to 8 bits with its own float32 scale and bias, so H·W bytes plus 8 bytes
per plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial, pi, sqrt

import numpy as np
from scipy.special import lpmv

from strata.capture.formats.native import HORIZON
from strata.core.errors import InputError
from strata.model.direction_lut import check_directions

LUMA = np.array([0.2126, 0.7152, 0.0722])
PTM_TERMS = 6
# Bytes of the per-plane scale and bias (two float32) beside each 8-bit coefficient plane.
PLANE_HEADER_BYTES = 8


def _plane_bytes(height: int, width: int, planes: int) -> int:
    return planes * (height * width + PLANE_HEADER_BYTES)


@dataclass(frozen=True)
class PTM:
    """RGB polynomial texture map: ``coeffs`` (H, W, 3, 6) float32, a0 … a5 per colour channel."""

    coeffs: np.ndarray

    @property
    def nbytes(self) -> int:
        h, w, c, n = self.coeffs.shape
        return _plane_bytes(h, w, c * n)


@dataclass(frozen=True)
class LRGBPTM:
    """LRGB polynomial texture map: luminance ``coeffs`` (H, W, 6) and per-texel ``colour`` ρ (H, W, 3), float32."""

    coeffs: np.ndarray
    colour: np.ndarray

    @property
    def nbytes(self) -> int:
        h, w, n = self.coeffs.shape
        return _plane_bytes(h, w, n + self.colour.shape[2])


@dataclass(frozen=True)
class HSH:
    """Hemispherical-harmonics fit: ``coeffs`` (H, W, 3, order²) float32, in the order (l, m = −l … l)."""

    coeffs: np.ndarray
    order: int

    @property
    def nbytes(self) -> int:
        h, w, c, n = self.coeffs.shape
        return _plane_bytes(h, w, c * n)


def check_lights(lights: np.ndarray) -> np.ndarray:
    """Light directions as float64 (m, 3), unit and at most :data:`~strata.capture.formats.native.HORIZON` below
    the horizon (the readers' rule: domes put their lowest ring there), or :class:`InputError` naming the light."""
    lights = check_directions(np.atleast_2d(np.asarray(lights, dtype=np.float64)), "lights", "light")
    below = np.flatnonzero(~(lights[:, 2] >= -HORIZON))
    if below.size:
        raise InputError("lights", f"light {below[0]}", f"z = {lights[below[0], 2]:.6g}: the light is more than "
                         f"{HORIZON:g} below the horizon (need z ≥ -{HORIZON:g})")
    return lights


def ptm_basis(lights: np.ndarray) -> np.ndarray:
    """The PTM terms (m, 6) (l_u², l_v², l_u l_v, l_u, l_v, 1) of light directions (m, 3)."""
    lu, lv = lights[:, 0], lights[:, 1]
    return np.stack([lu * lu, lv * lv, lu * lv, lu, lv, np.ones_like(lu)], axis=1)


def hsh_basis(lights: np.ndarray, order: int) -> np.ndarray:
    """The order² hemispherical harmonics (m, order²) of light directions (m, 3) (z ≥ 0)."""
    x = 2.0 * np.clip(lights[:, 2], 0.0, 1.0) - 1.0
    phi = np.arctan2(lights[:, 1], lights[:, 0])
    columns = []
    for band in range(order):
        for m in range(-band, band + 1):
            a = abs(m)
            k = sqrt((2 * band + 1) * factorial(band - a) / (2.0 * pi * factorial(band + a)))
            p = k * lpmv(a, band, x)
            columns.append(p if m == 0 else sqrt(2.0) * p * (np.cos(m * phi) if m > 0 else np.sin(a * phi)))
    return np.stack(columns, axis=1)


def _check_images(images: np.ndarray, lights: np.ndarray, terms: int) -> tuple[np.ndarray, np.ndarray]:
    stack = np.asarray(images, dtype=np.float64)
    if stack.ndim != 4 or stack.shape[3] != 3:
        raise InputError("images", "shape", f"expected (m, H, W, 3) linear RGB images, got {stack.shape}")
    lights = check_lights(lights)
    if len(lights) != len(stack):
        raise InputError("lights", "count", f"{len(lights)} lights for {len(stack)} images")
    if len(lights) < terms:
        raise InputError("lights", "count", f"{len(lights)} lights cannot determine {terms} coefficients per texel")
    return stack, lights


def _solve(design: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """Least-squares coefficients (H, W, C, n) of every texel from the shared design matrix (m, n)."""
    if np.linalg.matrix_rank(design) < design.shape[1]:
        raise InputError("lights", "directions", "the lights are degenerate: the basis is not determined by them")
    return np.einsum("nm,mhwc->hwcn", np.linalg.pinv(design), stack)


def fit_ptm(images: np.ndarray, lights: np.ndarray) -> PTM:
    """RGB-PTM of images (m, H, W, 3) (linear light) lit from unit directions (m, 3)."""
    stack, lights = _check_images(images, lights, PTM_TERMS)
    return PTM(coeffs=_solve(ptm_basis(lights), stack).astype(np.float32))


def fit_lrgb_ptm(images: np.ndarray, lights: np.ndarray) -> LRGBPTM:
    """LRGB-PTM of images (m, H, W, 3) (linear light) lit from unit directions (m, 3)."""
    stack, lights = _check_images(images, lights, PTM_TERMS)
    design = ptm_basis(lights)
    coeffs = _solve(design, (stack @ LUMA)[..., None])[:, :, 0]
    fitted = np.einsum("mn,hwn->mhw", design, coeffs)
    num = np.einsum("mhw,mhwc->hwc", fitted, stack)
    den = np.einsum("mhw,mhw->hw", fitted, fitted)[..., None]
    colour = np.divide(num, den, out=np.zeros_like(num), where=den > 0.0)
    return LRGBPTM(coeffs=coeffs.astype(np.float32), colour=colour.astype(np.float32))


def fit_hsh(images: np.ndarray, lights: np.ndarray, order: int) -> HSH:
    """Hemispherical harmonics of ``order`` (order² terms) per channel of images (m, H, W, 3) under lights (m, 3)."""
    if order < 1:
        raise InputError("hsh", "order", f"expected an order of at least 1, got {order}")
    stack, lights = _check_images(images, lights, order * order)
    return HSH(coeffs=_solve(hsh_basis(lights, order), stack).astype(np.float32), order=order)


def _relight(basis: np.ndarray, coeffs: np.ndarray, single: bool) -> np.ndarray:
    out = np.einsum("qn,hwcn->qhwc", basis, coeffs).astype(np.float32)
    return out[0] if single else out


def evaluate_ptm(model: PTM, light: np.ndarray) -> np.ndarray:
    """The image (H, W, 3) lit from one unit direction (3,), or images (q, H, W, 3) for directions (q, 3)."""
    lights = check_lights(light)
    return _relight(ptm_basis(lights), model.coeffs, np.ndim(light) == 1)


def evaluate_lrgb_ptm(model: LRGBPTM, light: np.ndarray) -> np.ndarray:
    """The image (H, W, 3) lit from one unit direction (3,), or images (q, H, W, 3) for directions (q, 3)."""
    lights = check_lights(light)
    luminance = np.einsum("qn,hwn->qhw", ptm_basis(lights), model.coeffs)
    out = (luminance[..., None] * model.colour).astype(np.float32)
    return out[0] if np.ndim(light) == 1 else out


def evaluate_hsh(model: HSH, light: np.ndarray) -> np.ndarray:
    """The image (H, W, 3) lit from one unit direction (3,), or images (q, H, W, 3) for directions (q, 3)."""
    lights = check_lights(light)
    return _relight(hsh_basis(lights, model.order), model.coeffs, np.ndim(light) == 1)
