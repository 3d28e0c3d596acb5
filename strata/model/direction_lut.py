"""Coefficients as functions of direction: cubic RBF interpolation, baked into octahedral look-up tables.

Thesis §4.2 and §4.4: the coefficient vectors y_i of the sample images, known at their view (or light)
directions d_i, are interpolated to any direction; the interpolation is cubic and done once, in
preprocessing, into 2D tables (one per basis image) indexed by direction, which the renderer samples
bilinearly per pixel.

Interpolant. With r_ij = ‖d_i − d_j‖ the chordal distance between unit vectors (= 2 sin(θ_ij / 2), a monotone
function of the angle θ_ij), the cubic radial basis function

    f(d) = Σ_i w_i φ(‖d − d_i‖) + c_0 + c · d,        φ(r) = r³,

passes through every sample when (W, c_0, c) solve the (n + 4)² system

    [Φ  P] [W]   [Y]
    [Pᵀ 0] [C] = [0],   Φ_ij = φ(r_ij),  P_i = (1, d_i),

for all k coefficient channels at once. Chordal rather than geodesic distance makes this a Euclidean RBF in
R³ restricted to the sphere, so r³ is conditionally positive definite of order 2 (Micchelli 1986) and the
system is non-singular whenever the samples do not all lie on one plane; for φ(θ) = θ³ no such guarantee is
known on the sphere. Samples on or near one plane are common: a turntable ring of views at one elevation. Then
the affine functions 1, x, y, z are (nearly) dependent on the samples, and P loses rank. Its weakest
direction would then be fitted to the ring's small wobble and extrapolated wildly off the ring: on
Middlebury's dino, a linear coefficient of 3·10⁵ made the table overflow float16. So the linear term is
taken in the span of P's right singular vectors whose singular values exceed 0.01 of the largest. This drops
the nearly dependent combination: on the dino ring the smallest ratio is 2·10⁻⁴, while the light cap of the
relighting tests has 0.12 and keeps all four. Near a sample θ and r agree to second order, so the
interpolant is the same in character.

Table. The R×R×k float32 table holds f (this RBF, or any function of direction: relighting bakes the
coefficient functions chosen by validation in :mod:`strata.model.coefficient_fit`) at the texel centres of
the octahedral map of the sphere or the hemisphere (:mod:`strata.model.octahedral`). :func:`lookup` samples
it bilinearly with texel centres at t = (i + 0.5)/R. On the hemisphere the border is the horizon and lookups
clamp to the edge texels. On the sphere the four neighbours are wrapped across the map's fold: one texel
beyond an edge is the mirror image in that edge (texel (R, j) is texel (R − 1, R − 1 − j), and likewise for
the other edges; beyond a corner is the opposite corner), because the edge points (1, v) and (1, −v) are one direction.

Baking. ``bake="samples"`` stores f at the texel centres. ``bake="least-squares"`` stores the table T whose
bilinear reconstruction B(T) is nearest to f over the whole map: min_T Σ_s ‖B(T)(d_s) − f(d_s)‖² over
:data:`LS_OVERSAMPLE`² directions per texel, uniform in the square. B is linear in T (four taps per
direction, :func:`taps`), so T solves the sparse normal equations (AᵀA + εI) T = Aᵀf, AᵀA having nine
non-zeros a row. Point samples leave the bilinear error −h²f''/8 between the centres all on one side; the
least-squares table spreads it around zero and also fits the half texel the lookups clamp at the
hemisphere's horizon. On SynthRTI material 1 (Dome → Test, 7/0/0) it lifts the held-out PSNR from 52.80 to
53.35 dB at R = 32 and to 54.46 at R = 48 (point samples at R = 64: 54.23). It can also lose: where the
coefficient function overfits the samples, the point-sampled table's blur is a useful smoothing (material 5:
33.28 → 32.73), which is why relighting chooses the bake by validation
(:func:`strata.model.relightable.fit_relightable_report`). Every renderer reads the table as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from strata.core.errors import InputError
from strata.model.octahedral import DOMAINS, Domain, encode, texel_directions

# Sample and query directions must have unit length to within this.
UNIT_TOLERANCE = 1e-4
Bake = Literal["samples", "least-squares"]
BAKES: tuple[Bake, ...] = ("samples", "least-squares")
# Directions per texel side at which a least-squares bake matches the function.
LS_OVERSAMPLE = 4


@dataclass(frozen=True)
class DirectionRBF:
    """A fitted cubic RBF: sample ``directions`` (n, 3) with their ``values`` (n, k), ``weights`` (n, k) and
    the linear term ``poly`` (4, k) (constant first, then x, y, z)."""

    directions: np.ndarray
    values: np.ndarray
    weights: np.ndarray
    poly: np.ndarray


@dataclass(frozen=True)
class DirectionLUT:
    """f at the texel centres of an octahedral map: ``table`` (R, R, k) float32 over the ``domain``."""

    table: np.ndarray
    domain: Domain

    @property
    def resolution(self) -> int:
        return self.table.shape[0]


def check_directions(dirs: np.ndarray, source: str, item: str = "direction") -> np.ndarray:
    """``dirs`` as a float64 (n, 3) array of unit vectors, or :class:`InputError` naming the first bad row
    (field ``"{item} {index}"``)."""
    d = np.asarray(dirs, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise InputError(source, "shape", f"expected (n, 3) directions, got {d.shape}")
    length = np.linalg.norm(d, axis=1)
    bad = np.flatnonzero(~(np.abs(length - 1.0) <= UNIT_TOLERANCE))
    if bad.size:
        raise InputError(source, f"{item} {bad[0]}", f"length {length[bad[0]]:.6g}, expected a unit vector")
    return d


def check_distinct(d: np.ndarray, source: str = "sample directions", item: str = "direction") -> None:
    """:class:`InputError` naming the later of the first two coinciding unit directions (n, 3), if any."""
    gram = d @ d.T
    np.fill_diagonal(gram, -1.0)
    i, j = np.unravel_index(np.argmax(gram), gram.shape)
    if gram[i, j] > 1.0 - 1e-12:
        raise InputError(source, f"{item} {max(i, j)}", f"coincides with {item} {min(i, j)}")


def cubic_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """φ(‖a_i − b_j‖) = ‖a_i − b_j‖³ for unit a (m, 3) and b (n, 3), from 2 − 2 a·b = ‖a − b‖²."""
    r2 = np.maximum(2.0 - 2.0 * (a @ b.T), 0.0)
    return r2 * np.sqrt(r2)


def _poly(d: np.ndarray) -> np.ndarray:
    return np.hstack([np.ones((len(d), 1)), d])


def fit(dirs: np.ndarray, values: np.ndarray, smoothing: float = 0.0) -> DirectionRBF:
    """The cubic RBF through ``values`` (n, k) (or (n,)) at unit sample directions ``dirs`` (n, 3).

    ``smoothing`` λ > 0 adds λ·mean(Φ) to Φ's diagonal (a smoothing spline instead of an interpolant), for
    samples so close together that the interpolant would oscillate between them."""
    d = check_directions(dirs, "sample directions")
    y = np.asarray(values, dtype=np.float64)
    y = y[:, None] if y.ndim == 1 else y
    if y.ndim != 2 or len(y) != len(d):
        raise InputError("sample values", "shape", f"expected ({len(d)}, k) values, got {np.shape(values)}")
    n = len(d)
    if n < 3:
        raise InputError("sample directions", "count", f"need at least 3 directions, got {n}")
    _, sv, vt = np.linalg.svd(_poly(d), full_matrices=False)
    basis = vt[sv > 0.01 * sv[0]].T  # (4, r): the affine functions the samples tell apart well
    p = _poly(d) @ basis
    r = p.shape[1]
    check_distinct(d)
    a = np.zeros((n + r, n + r))
    a[:n, :n] = cubic_kernel(d, d)
    a[:n, :n] += smoothing * a[:n, :n].mean() * np.eye(n)
    a[:n, n:] = p
    a[n:, :n] = p.T
    rhs = np.vstack([y, np.zeros((r, y.shape[1]))])
    sol = np.linalg.solve(a, rhs)
    return DirectionRBF(directions=d, values=y, weights=sol[:n], poly=basis @ sol[n:])


def direct(rbf: DirectionRBF, dirs: np.ndarray) -> np.ndarray:
    """The RBF evaluated exactly at unit query directions (m, 3): values (m, k)."""
    q = check_directions(dirs, "query directions")
    return cubic_kernel(q, rbf.directions) @ rbf.weights + _poly(q) @ rbf.poly


def nearest_sample(rbf: DirectionRBF, dirs: np.ndarray) -> np.ndarray:
    """The value of the sample nearest in angle to each unit query direction (m, 3): values (m, k)."""
    q = check_directions(dirs, "query directions")
    return rbf.values[np.argmax(q @ rbf.directions.T, axis=1)]


def build_lut(rbf: DirectionRBF | Callable[[np.ndarray], np.ndarray], resolution: int, domain: Domain,
              bake: Bake = "samples") -> DirectionLUT:
    """Bake the RBF, or any function of unit directions (m, 3) → values (m, k) (such as a
    :class:`strata.model.coefficient_fit.DirectionFunction`), into an R×R×k float32 table over the
    octahedral map of the ``domain``: its values at the texel centres, or the least-squares table (see the
    module)."""
    if domain not in DOMAINS:
        raise InputError("direction table", "domain", f"expected one of {DOMAINS}, got {domain!r}")
    if resolution < 2:
        raise InputError("direction table", "resolution", f"expected at least 2, got {resolution}")
    if bake not in BAKES:
        raise InputError("direction table", "bake", f"expected one of {BAKES}, got {bake!r}")

    def values(dirs: np.ndarray) -> np.ndarray:
        if isinstance(rbf, DirectionRBF):
            return cubic_kernel(dirs, rbf.directions) @ rbf.weights + _poly(dirs) @ rbf.poly
        return np.asarray(rbf(dirs), dtype=np.float64).reshape(len(dirs), -1)

    if bake == "samples":
        table = values(texel_directions(resolution, domain).reshape(-1, 3))
    else:
        dirs = texel_directions(resolution * LS_OVERSAMPLE, domain).reshape(-1, 3)
        index, weight = taps(resolution, domain, dirs)
        a = sparse.csr_matrix((weight.ravel(), (np.repeat(np.arange(len(dirs)), 4), index.ravel())),
                              shape=(len(dirs), resolution * resolution))
        normal = (a.T @ a).tocsc()
        normal += 1e-9 * normal.diagonal().mean() * sparse.identity(resolution * resolution, format="csc")
        table = spsolve(normal, a.T @ values(dirs)).reshape(resolution * resolution, -1)
    return DirectionLUT(table=table.reshape(resolution, resolution, -1).astype(np.float32), domain=domain)


def _wrap_sphere(i: np.ndarray, j: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel indices in [−1, R] folded back into the table across the sphere map's edges."""
    out = (i < 0) | (i >= r)
    i = np.where(i < 0, -1 - i, np.where(i >= r, 2 * r - 1 - i, i))
    j = np.where(out, r - 1 - j, j)
    out = (j < 0) | (j >= r)
    j = np.where(j < 0, -1 - j, np.where(j >= r, 2 * r - 1 - j, j))
    i = np.where(out, r - 1 - i, i)
    return i, j


def padded_sphere_table(table: np.ndarray) -> np.ndarray:
    """The (R + 2)² table with a one-texel border copied from across the sphere map's fold."""
    r = table.shape[0]
    i, j = np.meshgrid(np.arange(-1, r + 1), np.arange(-1, r + 1), indexing="ij")
    return table[_wrap_sphere(i, j, r)]


def taps(resolution: int, domain: Domain, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bilinear look-up of an R×R table at directions (m, 3) (any length > 0) as four taps each: flat
    texel indices (m, 4) into the table's R·R texels (row i·R + j) and their weights (m, 4), clamped at the
    hemisphere's horizon and wrapped across the sphere map's fold (see the module)."""
    r = resolution
    x = (encode(np.asarray(dirs, dtype=np.float64), domain) + 1.0) * (0.5 * r) - 0.5
    if domain == "hemisphere":
        x = np.clip(x, 0.0, r - 1.0)
        i0 = np.minimum(np.floor(x).astype(np.int64), r - 2)
    else:
        i0 = np.floor(x).astype(np.int64)  # in [−1, R − 1]: the neighbours may lie one texel across the fold
    f = x - i0
    fu, fv = f[:, 0], f[:, 1]
    index, weight = [], []
    for du, dv, w in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
        i, j = i0[:, 0] + du, i0[:, 1] + dv
        if domain == "sphere":
            i, j = _wrap_sphere(i, j, r)
        index.append(i * r + j)
        weight.append(w)
    return np.stack(index, axis=1), np.stack(weight, axis=1)


def lookup(lut: DirectionLUT, dirs: np.ndarray) -> np.ndarray:
    """Bilinear samples (m, k) of the table at directions (m, 3) (any length > 0)."""
    index, weight = taps(lut.resolution, lut.domain, dirs)
    flat = lut.table.reshape(lut.resolution * lut.resolution, -1)
    out = weight[:, 0:1] * flat[index[:, 0]]
    for t in range(1, 4):
        out += weight[:, t:t + 1] * flat[index[:, t]]
    return out
