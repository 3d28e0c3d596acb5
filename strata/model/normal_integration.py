"""Height from a normal map: Frankot–Chellappa on a rectangle, a least-squares (Poisson) solve inside any mask (§6.2).

**Frames.** Normals are in the fixed camera's surface frame (x right, y up, z toward the camera; see
:mod:`strata.model.photometric_stereo`), the map indexed (row, column) with row 0 at the top. The height h is
along z, in pixel units (one pixel = one unit of x and y), so the surface is z = h(x, y) with x = column and
y = −row. Its normal is n ∝ (−∂h/∂x, −∂h/∂y, 1), so in image coordinates the gradients to integrate are

    p = ∂h/∂column = −n_x / n_z,        q = ∂h/∂row = −∂h/∂y = +n_y / n_z

(the sign of q is where the image's downward rows meet the frame's upward y). n_z is clamped to at least
``min_nz`` (0.05, slopes up to ~20) first, so grazing or back-facing normals give large but finite slopes.
:func:`height_to_normals` is the inverse (central differences), for tests and synthetic data.

**Frankot–Chellappa** (:func:`frankot_chellappa`; Frankot & Chellappa 1988): the h whose gradient is closest to
(p, q) in L2 over the rectangle, found in the Fourier domain. Two changes to the textbook form, both for the
discrete, non-periodic data a relief gives:

- the FFT treats the map as periodic, which a relief is not (its left and right edges differ), so (p, q) is
  first mirrored to a 2H × 2W map (h even about each edge: p odd in the column direction and even in the row
  direction, q the other way round), which makes the periodic solution the one with a zero normal derivative at
  the rectangle's border (Neumann);
- the derivative is the forward difference of neighbouring pixels, not the continuous i ω (which rings at the
  mirror's kinks: a plain slope came back with ±18 % ripples): with a_c = e^{i ω_c} − 1, a_r = e^{i ω_r} − 1,
  ω the column and row frequencies (radians per pixel), and p̄, q̄ the targets of those differences (the mean
  of the two pixels' gradients, as below),

      ĥ(ω) = (ā_c p̂̄ + ā_r q̂̄) / (|a_c|² + |a_r|²),   ĥ(0) = 0.

That is the least-squares solution below on the full rectangle, exactly (the mirrored problem is four copies of
it), in O(N log N): 0.05 s at 320², 1 s at 1000², against 0.4 s and 11 s for the sparse solve (one core).

**Least squares inside a mask** (:func:`poisson_integrate`): the unknowns are h at the mask's pixels; every pair
of 4-neighbours both inside the mask gives one equation, its difference equal to the mean of the two pixels'
gradients (``h[r, c+1] − h[r, c] = (p[r, c] + p[r, c+1]) / 2``, and likewise down the rows with q). Pairs that
leave the mask give no equation, which is the natural (Neumann) boundary at the mask's edge. The normal
equations DᵀD h = Dᵀ b are the discrete Poisson equation ∇²h = ∂p/∂c + ∂q/∂r. They are singular: each
connected part of the mask (4-neighbours) is free to shift, so each part's first pixel is pinned to 0, the rest
solved directly (``scipy.sparse.linalg.spsolve``, SuperLU), and then each part's mean subtracted.

**Result** (:func:`integrate_normals`): height (H, W) float32 in pixels, zero mean over the mask, 0 outside it.
``method="auto"`` uses Frankot–Chellappa when the mask is the whole rectangle and the least-squares solve
otherwise. A height from normals is known only up to that constant (and, for a mask of several parts, one
constant per part).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.ndimage import label
from scipy.sparse.linalg import spsolve

from strata.core.errors import InputError

MIN_NZ = 0.05
METHODS = ("auto", "frankot_chellappa", "poisson")


def gradients(normals: np.ndarray, min_nz: float = MIN_NZ) -> tuple[np.ndarray, np.ndarray]:
    """(p, q) = (∂h/∂column, ∂h/∂row) = (−n_x / n_z, n_y / n_z) of surface-frame normals (H, W, 3), n_z ≥ min_nz."""
    n = np.asarray(normals, np.float64)
    nz = np.maximum(n[..., 2], min_nz)
    return -n[..., 0] / nz, n[..., 1] / nz


def height_to_normals(height: np.ndarray) -> np.ndarray:
    """Unit surface-frame normals (H, W, 3) float32 of a height map (pixel units) by central differences
    (one-sided at the border): n ∝ (−∂h/∂column, ∂h/∂row, 1)."""
    h = np.asarray(height, np.float64)
    if h.ndim != 2 or min(h.shape) < 2:
        raise InputError("height", "shape", f"expected an (H, W) height map with H, W ≥ 2, got {h.shape}")
    dr, dc = np.gradient(h)
    n = np.stack([-dc, dr, np.ones_like(h)], axis=-1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def _check(normals: np.ndarray, mask: np.ndarray | None, min_nz: float) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(normals)
    if n.ndim != 3 or n.shape[2] != 3 or n.shape[0] < 1 or n.shape[1] < 1:
        raise InputError("normals", "shape", f"expected (H, W, 3) normals, got {n.shape}")
    if mask is None:
        keep = np.ones(n.shape[:2], bool)
    else:
        keep = np.asarray(mask)
        if keep.shape != n.shape[:2]:
            raise InputError("mask", "shape", f"expected {n.shape[:2]} like the normals, got {keep.shape}")
        keep = keep.astype(bool)
    if not keep.any():
        raise InputError("mask", "values", "the mask is empty: no pixel to integrate")
    inside = np.asarray(n[keep], np.float64)
    if not np.isfinite(inside).all():
        raise InputError("normals", "values", "non-finite normal inside the mask")
    if not (0.0 < float(min_nz) <= 1.0):
        raise InputError("normal integration", "min_nz", f"expected a value in (0, 1], got {min_nz}")
    return np.where(keep[..., None], np.asarray(n, np.float64), [0.0, 0.0, 1.0]), keep


def frankot_chellappa(normals: np.ndarray, min_nz: float = MIN_NZ) -> np.ndarray:
    """Height (H, W) float32 in pixels, zero mean, from normals (H, W, 3) over the whole rectangle (module
    docstring: the FFT solution on the mirrored map)."""
    n, _ = _check(normals, None, min_nz)
    p, q = gradients(n, min_nz)
    return _frankot_chellappa(p, q).astype(np.float32)


def _frankot_chellappa(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    h, w = p.shape
    top_p = np.concatenate([p, -p[:, ::-1]], axis=1)  # p odd about the right edge (h even)
    top_q = np.concatenate([q, q[:, ::-1]], axis=1)
    pe = np.concatenate([top_p, top_p[::-1]], axis=0)  # p even about the bottom edge
    qe = np.concatenate([top_q, -top_q[::-1]], axis=0)  # q odd about it
    pe = 0.5 * (pe + np.roll(pe, -1, axis=1))  # the target of h[r, c+1] − h[r, c]
    qe = 0.5 * (qe + np.roll(qe, -1, axis=0))  # the target of h[r+1, c] − h[r, c]
    ac = np.exp(2j * np.pi * np.fft.fftfreq(2 * w))[None, :] - 1.0  # symbol of the forward difference
    ar = np.exp(2j * np.pi * np.fft.fftfreq(2 * h))[:, None] - 1.0
    denom = np.abs(ac) ** 2 + np.abs(ar) ** 2
    denom[0, 0] = 1.0
    spectrum = (np.conj(ac) * np.fft.fft2(pe) + np.conj(ar) * np.fft.fft2(qe)) / denom
    spectrum[0, 0] = 0.0
    out = np.real(np.fft.ifft2(spectrum))[:h, :w]
    return out - out.mean()


def poisson_integrate(normals: np.ndarray, mask: np.ndarray | None = None, min_nz: float = MIN_NZ) -> np.ndarray:
    """Height (H, W) float32 in pixels from normals (H, W, 3) inside ``mask`` (any shape; None: everything), by
    sparse least squares with a Neumann boundary at the mask's edge; each connected part has zero mean, and
    pixels outside the mask are 0."""
    n, keep = _check(normals, mask, min_nz)
    p, q = gradients(n, min_nz)
    h, w = keep.shape
    index = np.full((h, w), -1, np.int64)
    index[keep] = np.arange(int(keep.sum()))
    rows, cols, vals, rhs = [], [], [], []
    count = 0
    for a, b, g in ((index[:, :-1], index[:, 1:], 0.5 * (p[:, :-1] + p[:, 1:])),
                    (index[:-1, :], index[1:, :], 0.5 * (q[:-1, :] + q[1:, :]))):
        both = (a >= 0) & (b >= 0)
        k = int(both.sum())
        eq = np.arange(count, count + k)
        rows += [eq, eq]
        cols += [b[both], a[both]]
        vals += [np.ones(k), -np.ones(k)]
        rhs.append(g[both])
        count += k
    out = np.zeros((h, w), np.float64)
    parts, k = label(keep)  # 4-connected, as the equations connect pixels
    labels, first = np.unique(parts.ravel(), return_index=True)
    first = first[labels > 0]  # each part's first pixel (raster order)
    free = np.ones(int(keep.sum()), bool)
    free[index.ravel()[first]] = False  # pinned to 0: removes each part's free constant
    if count and free.any():
        d = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(count, free.size))[:, free]
        z = np.zeros(free.size)
        z[free] = spsolve((d.T @ d).tocsc(), d.T @ np.concatenate(rhs), permc_spec="MMD_AT_PLUS_A")
        out[keep] = z
    sums = np.bincount(parts.ravel(), weights=out.ravel(), minlength=k + 1)
    sizes = np.bincount(parts.ravel(), minlength=k + 1)
    out -= np.where(parts > 0, (sums / np.maximum(sizes, 1))[parts], 0.0)  # each part's mean to zero
    return out.astype(np.float32)


def integrate_normals(normals: np.ndarray, mask: np.ndarray | None = None, *, method: str = "auto",
                      min_nz: float = MIN_NZ) -> np.ndarray:
    """Height (H, W) float32 in pixel units, zero mean over ``mask`` and 0 outside it, from surface-frame normals
    (H, W, 3): ``method`` ``"frankot_chellappa"`` (a full rectangle only), ``"poisson"`` (any mask) or ``"auto"``
    (the first when the mask is everything, else the second)."""
    if method not in METHODS:
        raise InputError("normal integration", "method", f"expected one of {', '.join(METHODS)}, got {method!r}")
    _, keep = _check(normals, mask, min_nz)
    full = bool(keep.all())
    if method == "frankot_chellappa" and not full:
        raise InputError("normal integration", "method", "Frankot–Chellappa needs the whole rectangle; the mask "
                         f"leaves out {int((~keep).sum())} pixels (use method='poisson')")
    if method == "frankot_chellappa" or (method == "auto" and full):
        return frankot_chellappa(normals, min_nz)
    return poisson_integrate(normals, keep, min_nz)
