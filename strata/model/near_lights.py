"""Near lights: per-texel light directions, and images rectified to distant lights (ch. 4, §4.4).

A relightable dynamic texture (:mod:`strata.model.relightable`) gives each image one light direction, and its
coefficients are functions of that one direction: the model means *distant* (directional) lights. A real RTI
dome, though, is a hemisphere of LEDs only a little wider than the object, so its lights are points at a
finite distance. Each texel of a flat object then sees a light from its own direction, tens of degrees off
the one the image is labelled with, and the light's irradiance falls off with the squared distance. This is
why RTI tools ask for the dome's radius or take light positions: RTIBuilder, and CNR's ``relight`` (Ponchio
et al.), which handles directional, dome (directions + radius) and 3D-position light setups. The thesis
chooses the dynamic texture's parameter per pixel when *rendering* (§4.4). This module does the same when
*fitting*. It turns each near-lit photograph into the image a distant light would give, so the fitted model,
its file format and every renderer stay as they are.

**Geometry** (the model's surface frame: x right, y up, z toward the camera; the image is the rectangle
``extent`` of the plane z = 0, by default :func:`strata.model.relightable.image_quad`: centred on the origin,
its longer side 1 unit). Texel (row r, col c) of an H×W image covering ``(x₀, x₁, y₀, y₁)`` is the point
``x = (x₀ + (c + ½)(x₁ − x₀)/W, y₁ − (r + ½)(y₁ − y₀)/H, 0)``. Light i is a point ``p_i`` (same length unit,
``p_i,z > 0``: above the surface plane, so above every texel). It reaches texel x from

    d_i(x) = (p_i − x) / |p_i − x|,

with irradiance ∝ 1/|p_i − x|². The image is labelled with the **nominal direction** ``l_i = p_i/|p_i|``,
the direction at the origin (the quad's centre), which the model will be indexed by. The **falloff
correction** ``g_i(x) = |p_i − x|² / |p_i|²`` scales each observation to the irradiance the centre receives.
It is optional and on by default, since a dome's LEDs are nearly point sources. A dome of radius R centred at c
puts its lights at ``p_i = c + R·l_i`` for its unit directions (:func:`dome_positions`).

**Rectification.** For texel x, the m observations ``J_i(x) = g_i(x) I_i(x)`` are samples of the texel's
reflectance field at the m directions ``d_i(x)``. A distant light from ``l_i`` would show that field at
``l_i``. So the field is interpolated per texel through the texel's own samples, with the cubic RBF of
:mod:`strata.model.direction_lut` (φ(r) = r³ of the chordal distance plus an affine term, thesis §4.2):

    J_rect,i(x) = f_x(l_i),    f_x(d_j(x)) = J_j(x) for every j.

The interpolant is linear in the samples, so ``J_rect(x) = X(x) J(x)``, with an m×m operator X(x) that
depends on the geometry alone: ``X = [E S⁻¹]_{:, :m}``. Here ``S = [[Φ, P], [Pᵀ, 0]]`` is the texel's RBF
system (``Φ_jk = φ(|d_j − d_k|)``, ``P_j = t(d_j)``) and ``E = [φ(|l_i − d_j|), t(l_i)]`` evaluates it at
the nominal directions. The polynomial terms ``t(d)`` are the constant and the linear functions
``(d − μ)·u_k`` along those principal axes u_k of the nominal directions (mean μ) over which the directions
spread by more than 0.01 (:data:`AXIS_SPREAD`). That is the rule of :func:`strata.model.direction_lut.fit`
in another form: a single ring of lights (no spread across its plane), or fewer than four lights, does not
make S singular. The same terms serve every texel. Where ``d_j(x) = l_j`` (at the centre, or for a distant
light), X is the identity. The interpolant reproduces its terms exactly, so a Lambertian texel
(``ρ n·d``, affine in d) is rectified exactly. Values below 0 (RBF extrapolation) are clipped to 0, because
radiance is never negative.

``method="ptm"`` is the low-order alternative. Per texel it fits PTM's biquadratic
``f_x(d) = t(d)ᵀ c_x``, ``t = (d_x², d_y², d_x d_y, d_x, d_y, 1)``, by least squares. It keeps each
observation's residual, ``J_rect,i = J_i + f_x(l_i) − f_x(d_i(x))``, i.e.
``X = I + (T(l) − T(d)) (TᵀT)⁻¹ Tᵀ``. Highlights and shadow edges then stay where the near light put them.
On the light stage (``bench/near_lights.py``: 48 lights, dome radius 1 relief width) its rectified images
are 31.2 dB from the distant-lit truth, against 36.8 dB for the RBF, and a model fitted to them is 0.8 dB
worse on held-out distant lights.

**Cost.** X varies slowly over the image, at most as fast as the directions: their rate of change is
``1/|p_i − x|`` per unit of length. So X is computed (batched solves) only at a grid of nodes at texel
centres, dense enough that the directions turn by at most :data:`CELL_DEG` between neighbouring nodes, and
with no cell wider than :data:`CELL_TEXELS` texels. Inside a cell each texel first fits its own samples by
least squares in the method's terms, ``J ≈ T(d(x)) c(x)`` (normal equations, batched, a ridge of 10⁻⁸ of
their mean diagonal). That part moves exactly, to ``T(l) c(x)``, since X reproduces its terms. Only the
residual goes through the bilinear blend of the cell's four node operators:

    J_rect(x) = T(l) c(x) + Σ_k w_k(x) X_k (J(x) − T(d(x)) c(x)).

At a node this is exactly X J. Between nodes the blend errs only on the residual, so the Lambertian case
stays exact. Each cell is done in float64 on its own, so memory stays bounded. On the light stage, 4° cells
give the same rectified images as a node at every texel (36.84 dB both; at most 0.003 apart in linear
RGB), about 10× faster. The cost is O(m²) per texel: about 15 µs per texel for 60 lights on one core.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from strata.core.errors import InputError
from strata.model.direction_lut import check_directions, check_distinct
from strata.model.reflectance_fit import ptm_basis

# The grid of operator nodes: at most this angle (degrees) of direction change between neighbouring nodes ...
CELL_DEG = 4.0
# ... and at most this many texels between them along either axis.
CELL_TEXELS = 64
METHODS = ("rbf", "ptm")
# A linear term of the RBF needs the nominal directions to spread at least this far along its axis.
AXIS_SPREAD = 0.01
# The ridge of every normal-equation solve, relative to the mean of its diagonal.
RIDGE = 1e-8
SOURCE = "near lights"


def default_extent(size: tuple[int, int]) -> tuple[float, float, float, float]:
    """``(x₀, x₁, y₀, y₁)`` of :func:`strata.model.relightable.image_quad` for an H×W image: centred on the
    origin, its longer side 1 unit."""
    h, w = (int(s) for s in size)
    longer = float(max(w, h))
    return (-w / longer / 2.0, w / longer / 2.0, -h / longer / 2.0, h / longer / 2.0)


def _check_extent(extent: Sequence[float] | None, size: tuple[int, int]) -> tuple[float, float, float, float]:
    if extent is None:
        return default_extent(size)
    e = np.asarray(extent, dtype=np.float64)
    if e.shape != (4,) or not np.isfinite(e).all() or not (e[0] < e[1] and e[2] < e[3]):
        raise InputError(SOURCE, "extent", f"expected finite (x0, x1, y0, y1) with x0 < x1 and y0 < y1, "
                         f"got {np.asarray(extent).tolist()}")
    return tuple(float(v) for v in e)


def _texel_xy(size: tuple[int, int], extent: tuple[float, float, float, float], rows: np.ndarray,
              cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface-frame x and y of (possibly fractional) texel rows and columns."""
    h, w = size
    x0, x1, y0, y1 = extent
    return x0 + (cols + 0.5) * (x1 - x0) / w, y1 - (rows + 0.5) * (y1 - y0) / h


def texel_points(size: tuple[int, int], extent: Sequence[float] | None = None) -> np.ndarray:
    """Surface-frame points (H, W, 3) of the texel centres of an H×W image covering ``extent``
    ``(x₀, x₁, y₀, y₁)`` of the plane z = 0 (default: :func:`default_extent`)."""
    h, w = (int(s) for s in size)
    ext = _check_extent(extent, (h, w))
    rows, cols = np.mgrid[:h, :w].astype(np.float64)
    x, y = _texel_xy((h, w), ext, rows, cols)
    return np.stack([x, y, np.zeros_like(x)], -1)


def check_positions(positions: np.ndarray, count: int | None = None) -> np.ndarray:
    """Light positions as float64 (m, 3): finite and above the surface plane (z > 0), or :class:`InputError`
    naming the first bad light."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(SOURCE, "positions", f"expected (m, 3) light positions, got shape {p.shape}")
    if count is not None and len(p) != count:
        raise InputError(SOURCE, "positions", f"{len(p)} light positions for {count} images")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if bad.size:
        raise InputError(SOURCE, f"light {bad[0]}", f"position {p[bad[0]].tolist()} is not finite")
    low = np.flatnonzero(~(p[:, 2] > 0.0))
    if low.size:
        raise InputError(SOURCE, f"light {low[0]}", f"z = {p[low[0], 2]:.6g}: the light is on or below the "
                         "surface plane z = 0, so it cannot light the texels the camera sees (need z > 0)")
    return p


def dome_positions(directions: np.ndarray, radius: float, centre: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Positions ``c + R·l_i`` (m, 3) of lights on a dome of ``radius`` R centred at ``centre`` c (surface
    frame, the quad's units), from their unit surface-frame ``directions`` l_i (m, 3)."""
    d = check_directions(directions, SOURCE, "light")
    r = float(radius)
    if not (math.isfinite(r) and r > 0.0):
        raise InputError(SOURCE, "radius", f"expected a positive finite dome radius, got {radius}")
    c = np.asarray(centre, dtype=np.float64)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise InputError(SOURCE, "centre", f"expected a finite 3-vector, got {np.asarray(centre).tolist()}")
    return c + r * d


def nominal_directions(positions: np.ndarray) -> np.ndarray:
    """The unit directions ``p_i/|p_i|`` (m, 3) of the lights seen from the origin: what a model fitted to
    rectified images is indexed by."""
    p = check_positions(positions)
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def texel_lights(positions: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per light and point: the unit direction ``d_i(x)`` toward the light (m, ..., 3) and the falloff
    correction ``g_i(x) = |p_i − x|²/|p_i|²`` (m, ...) that scales an observation to the centre's
    irradiance, for surface-frame ``points`` (..., 3) (:func:`texel_points`)."""
    p = check_positions(positions)
    x = np.asarray(points, dtype=np.float64)
    if x.shape[-1:] != (3,):
        raise InputError(SOURCE, "points", f"expected (..., 3) points, got shape {x.shape}")
    to = p.reshape((len(p),) + (1,) * (x.ndim - 1) + (3,)) - x[None]
    dist2 = (to * to).sum(-1)
    return to / np.sqrt(dist2)[..., None], dist2 / (p * p).sum(1).reshape((len(p),) + (1,) * (x.ndim - 1))


def _affine_basis(nominal: np.ndarray) -> np.ndarray:
    """(4, r): the constant and the linear functions of (1, x, y, z) that the nominal directions tell apart,
    ``(d − μ)·u_k`` along the principal axes u_k of the directions (mean μ) whose spread (standard deviation)
    exceeds :data:`AXIS_SPREAD`: on a single ring of lights the axis across the ring's plane is left out."""
    mean = nominal.mean(axis=0)
    _, sv, vt = np.linalg.svd(nominal - mean, full_matrices=False)
    axes = vt[sv / math.sqrt(len(nominal)) > AXIS_SPREAD]
    return np.column_stack([[1.0, 0.0, 0.0, 0.0], *(np.concatenate([[-(u @ mean)], u]) for u in axes)])


def _rbf_operators(dirs: np.ndarray, nominal: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Per node: X (t, m, m) with X @ samples = the cubic RBF through samples at ``dirs`` (t, m, 3),
    evaluated at the ``nominal`` directions (m, 3)."""
    t, m, _ = dirs.shape
    r = basis.shape[1]
    gram = np.einsum("tjc,tkc->tjk", dirs, dirs)
    r2 = np.maximum(2.0 - 2.0 * gram, 0.0)
    system = np.zeros((t, m + r, m + r))
    system[:, :m, :m] = r2 * np.sqrt(r2)
    poly = np.concatenate([np.ones((t, m, 1)), dirs], -1) @ basis
    system[:, :m, m:] = poly
    system[:, m:, :m] = poly.transpose(0, 2, 1)
    r2q = np.maximum(2.0 - 2.0 * np.einsum("ic,tjc->tij", nominal, dirs), 0.0)
    query_poly = np.hstack([np.ones((m, 1)), nominal]) @ basis
    evaluate = np.concatenate([r2q * np.sqrt(r2q), np.broadcast_to(query_poly, (t, m, r))], -1)  # (t, i, m + r)
    # S is symmetric: X = E S⁻¹ restricted to the sample columns = (S⁻¹ Eᵀ)ᵀ restricted to the sample rows
    return np.linalg.solve(system, evaluate.transpose(0, 2, 1))[:, :m].transpose(0, 2, 1)


def _ptm_operators(dirs: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """Per node: X = I + (A(l) − A(d)) (AᵀA)⁻¹ Aᵀ (t, m, m), the least-squares biquadratic correction."""
    t, m, _ = dirs.shape
    design = ptm_basis(dirs.reshape(-1, 3)).reshape(t, m, -1)
    normal = np.einsum("tja,tjb->tab", design, design)
    k = normal.shape[1]
    normal += RIDGE * (np.trace(normal, axis1=1, axis2=2) / k)[:, None, None] * np.eye(k)
    fit = np.linalg.solve(normal, design.transpose(0, 2, 1))  # (t, k, m): (AᵀA)⁻¹ Aᵀ
    shift = ptm_basis(nominal)[None] - design  # (t, i, k)
    return np.eye(m) + shift @ fit


def _axis_cells(n: int, pitch: float, step: float) -> tuple[np.ndarray, list[tuple[int, int, np.ndarray]]]:
    """Node positions (fractional texel indices) along an axis of ``n`` texels of size ``pitch``, nodes at
    most ``step`` apart in length and :data:`CELL_TEXELS` in texels; per cell, its texel range and the
    fraction of the way to its upper node of each texel."""
    if n == 1:
        return np.zeros(1), [(0, 1, np.zeros(1))]
    cells = max(math.ceil((n - 1) * pitch / step), math.ceil((n - 1) / CELL_TEXELS), 1)
    cells = min(cells, n - 1)
    nodes = np.linspace(0.0, n - 1.0, cells + 1)
    index = np.minimum(np.floor(np.arange(n) * cells / (n - 1)).astype(int), cells - 1)
    out = []
    for j in range(cells):
        texels = np.flatnonzero(index == j)
        out.append((int(texels[0]), int(texels[-1]) + 1, (texels - nodes[j]) / (nodes[j + 1] - nodes[j])))
    return nodes, out


def rectify_near_lights(images: np.ndarray, positions: np.ndarray, *, extent: Sequence[float] | None = None,
                        falloff: bool = True, method: Literal["rbf", "ptm"] = "rbf"
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Images (m, H, W, 3), linear RGB, lit by point lights at ``positions`` (m, 3) in the surface frame,
    turned into the images distant lights from the nominal directions would give (module docstring).

    ``extent`` ``(x₀, x₁, y₀, y₁)``: the rectangle of the plane z = 0 the images cover, in the positions'
    unit (default :func:`default_extent`: the model's quad, its longer side 1 unit). ``falloff``: also
    scale every observation to the irradiance at the origin. ``method``: ``"rbf"`` (per-texel cubic RBF
    interpolation) or ``"ptm"`` (per-texel biquadratic correction). Returns the rectified images (float32,
    ≥ 0) and the nominal directions (m, 3) to fit them with."""
    stack = np.asarray(images)
    if stack.ndim != 4 or stack.shape[3] != 3 or len(stack) < 1:
        raise InputError(SOURCE, "images", f"expected (m, H, W, 3) linear RGB images, got shape {stack.shape}")
    m, h, w = stack.shape[:3]
    p = check_positions(positions, m)
    if method not in METHODS:
        raise InputError(SOURCE, "method", f"expected one of {METHODS}, got {method!r}")
    if method == "ptm" and m < 6:
        raise InputError(SOURCE, "positions", f"{m} lights cannot determine the 6 PTM terms of method 'ptm'")
    ext = _check_extent(extent, (h, w))
    finite = np.isfinite(stack).reshape(m, -1).all(axis=1)
    if not finite.all():
        raise InputError(SOURCE, f"image {int(np.flatnonzero(~finite)[0])}", "contains a non-finite value")
    nominal = p / np.linalg.norm(p, axis=1, keepdims=True)
    check_distinct(nominal, SOURCE, "light")

    # the nearest any light comes to the image's rectangle bounds how fast the directions turn over it
    x0, x1, y0, y1 = ext
    nearest = np.stack([np.clip(p[:, 0], x0, x1), np.clip(p[:, 1], y0, y1), np.zeros(m)], 1)
    step = math.radians(CELL_DEG) * float(np.linalg.norm(p - nearest, axis=1).min())
    row_nodes, row_cells = _axis_cells(h, (y1 - y0) / h, step)
    col_nodes, col_cells = _axis_cells(w, (x1 - x0) / w, step)
    basis = _affine_basis(nominal) if method == "rbf" else None

    def node_row(i: int) -> np.ndarray:
        x, y = _texel_xy((h, w), ext, np.full(len(col_nodes), row_nodes[i]), col_nodes)
        dirs, _ = texel_lights(p, np.stack([x, y, np.zeros_like(x)], -1))  # (m, nodes, 3)
        dirs = dirs.transpose(1, 0, 2)
        return _rbf_operators(dirs, nominal, basis) if method == "rbf" else _ptm_operators(dirs, nominal)

    def terms(dirs: np.ndarray) -> np.ndarray:
        """The method's polynomial terms (..., r) at directions (..., 3): what its operators reproduce."""
        if method == "ptm":
            return ptm_basis(dirs.reshape(-1, 3)).reshape(*dirs.shape[:-1], -1)
        return np.concatenate([np.ones((*dirs.shape[:-1], 1)), dirs], -1) @ basis

    nominal_terms = terms(nominal)
    out = np.empty((m, h, w, 3), dtype=np.float32)
    upper = node_row(0)
    for i, (a, b, fy) in enumerate(row_cells):
        lower, upper = upper, (node_row(i + 1) if len(row_nodes) > 1 else upper)
        for j, (c, d, fx) in enumerate(col_cells):
            j1 = min(j + 1, len(col_nodes) - 1)
            x, y = _texel_xy((h, w), ext, *np.mgrid[a:b, c:d].astype(np.float64))
            dirs, gain = texel_lights(p, np.stack([x, y, np.zeros_like(x)], -1))
            block = stack[:, a:b, c:d].astype(np.float64)
            if falloff:
                block *= gain[..., None]
            # the texel's own least-squares fit in the terms moves exactly; the operators carry the residual
            own = terms(dirs.reshape(m, -1, 3).transpose(1, 0, 2))  # (t, m, r)
            samples = block.reshape(m, -1, 3).transpose(1, 0, 2)  # (t, m, 3)
            own_t = own.transpose(0, 2, 1)
            normal = own_t @ own
            normal += RIDGE * (np.trace(normal, axis1=1, axis2=2) / normal.shape[1])[:, None, None] * \
                np.eye(normal.shape[1])
            coef = np.linalg.solve(normal, own_t @ samples)  # (t, r, 3)
            residual = (samples - own @ coef).transpose(1, 0, 2).reshape(m, -1)
            acc = (nominal_terms @ coef).transpose(1, 0, 2).reshape(block.shape)
            wy, wx = (1 - fy, fy), (1 - fx, fx)
            for op, weight in ((lower[j], np.outer(wy[0], wx[0])), (lower[j1], np.outer(wy[0], wx[1])),
                               (upper[j], np.outer(wy[1], wx[0])), (upper[j1], np.outer(wy[1], wx[1]))):
                if weight.any():
                    acc += (op @ residual).reshape(block.shape) * weight[None, :, :, None]
            out[:, a:b, c:d] = np.maximum(acc, 0.0)
    return out, nominal
