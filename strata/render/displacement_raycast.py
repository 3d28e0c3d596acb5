"""CPU reference ray caster for displacement mapping, the meso tier (thesis §5.2, §5.4).

**Surface.** A displacement map over a base mesh with per-vertex unit normals nᵢ defines, for barycentrics
b of a base triangle and its texture coordinates (u, v) = Σ bᵢ uvᵢ, the surface S(b) = P(b) + d(u, v)·N(b)
with P = Σ bᵢ pᵢ and N = Σ bᵢ nᵢ (linearly interpolated, not renormalized). d is the height image sampled
bilinearly as a GPU samples with LINEAR filtering and CLAMP_TO_EDGE (:func:`strata.render.software.
texel_position`; uv origin at the texture's top-left corner).

**Displacement volumes (§5.2.2)** — prisms split into three tetrahedra, each mapped affinely to texture
space — are :mod:`strata.render.displacement_volume`, shared with the GPU caster.

**Sampling (§5.2.1).** On [t_in, t_out] the ray is sampled at N points t_k = t_in + k (t_out − t_in)/(N − 1),
both ends included, so the exit sample of one tetrahedron is the entry sample of the next. At each sample the
ray's height h_k is compared with d_k = d(u_k, v_k). The hit is the first sample with h_k ≤ d_k that follows
one with h_{k−1} > d_{k−1} (an above → below crossing; a ray that enters below the surface, through a bottom
face or a boundary side wall, is inside the object and no surface there faces it, which is what gives
correct silhouettes), refined by the secant between the two samples:
t* = t_{k−1} + (t_k − t_{k−1}) g_{k−1} / (g_{k−1} − g_k), g = h − d. N is fixed (``samples``) or, with the
variable sampling rate of §5.4.3, N = ⌈ρ·ℓ⌉ + 1 clamped to [``min_samples``, ``max_samples``], ℓ the segment's
length in texels projected on the texture plane and ρ the samples per texel. The nearest hit over all
tetrahedra wins; its depth is the camera z of the hit (the ray r = Rᵀ K⁻¹ (x, y, 1) has camera z 1 per unit t,
so t* is the depth).

**Exact mode (validation).** Instead of the tetrahedra, each prism is searched over the ray's interval through
its bounding box (the curved prism lies in the convex hull of its six vertices, hence in the box). At each of
``exact_samples`` samples the exact inverse (b₁, b₂, h) of X = P(b) + h N(b) is found by Newton's method
(Jacobian [e₁ + h f₁, e₂ + h f₂, N(b)], eᵢ = pᵢ − p₀, fᵢ = nᵢ − n₀, warm-started from the previous sample),
and g = h − d(uv(b̂)) with b̂ the barycentrics clamped to the triangle (so g continues across the edges into the
neighbour's surface without reading other charts). An above → below change of g is refined to convergence by
the Illinois variant of regula falsi and accepted if the root lies in the prism (b inside the triangle,
h ∈ [d_lo, d_hi]). This solves the true surface S = P + dN up to the root-finder's tolerance, whatever the
volumes, so full and tight volumes give the same hits.

**Acceleration.** Like a rasterizer: every prism's six vertices are projected and the prism visits only the
pixels of their bounding rectangle (the whole image if a vertex lies behind the near plane); prisms are binned
into bands of rows, which run in parallel without sharing pixels. A segment that starts behind the nearest hit
so far is skipped (early z rejection, §5.4.1).

**Planar displacement (§5.2.1).** :func:`raycast_planar` handles one rectangle: local coordinates (u, v, w)
with u, v ∈ [0, 1] along the rectangle's edges and w the height along its normal are mapped to the world by an
affine ``rect_transform`` (the texture space of §5.2.1, up to the height scale). The ray, mapped into local
space, is clipped to the box [0, 1]² × [0, s]; samples outside the texture rectangle never arise, which is the
rejection that makes silhouettes correct at grazing angles.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, prange

from strata.core.camera import Camera
from strata.render.displacement_volume import (
    INTERACTIVE,
    DisplacedFrame,
    HitAppearance,
    RaycastOptions,
    finish_frame,
    object_frame,
    planar_normals,
    planar_setup,
    ray_setup,
    tetrahedron_maps,
    volume_bounds,
)
from strata.render.sampling import texel_position

if TYPE_CHECKING:
    from strata.model.displacement_bake import DisplacementMap

BAND_ROWS = 8  # image rows per band of the parallel loop
EXACT_ITERATIONS = 48  # regula falsi steps of the exact mode's refinement
TIE = 1e-12  # a missed tetrahedron is tried grown by this of Σ|λ_o| (about 10⁴ float64 roundings): no face is lost


# -- shared pieces ------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _pixel_direction(pixel_to_dir: np.ndarray, x: int, y: int) -> tuple[float, float, float]:
    """The (unnormalized) object-frame direction of pixel (x, y)'s ray: pixel_to_dir · (x, y, 1)."""
    return (pixel_to_dir[0, 0] * x + pixel_to_dir[0, 1] * y + pixel_to_dir[0, 2],
            pixel_to_dir[1, 0] * x + pixel_to_dir[1, 1] * y + pixel_to_dir[1, 2],
            pixel_to_dir[2, 0] * x + pixel_to_dir[2, 1] * y + pixel_to_dir[2, 2])


@njit(cache=True, inline="always")
def _height_at(height: np.ndarray, u: float, v: float) -> float:
    h, w = height.shape
    x0, x1, fx = texel_position(u, w)
    y0, y1, fy = texel_position(v, h)
    top = height[y0, x0] * (1 - fx) + height[y0, x1] * fx
    bottom = height[y1, x0] * (1 - fx) + height[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _pixel_boxes(points: np.ndarray, camera: Camera, linear: np.ndarray, offset: np.ndarray, near: float
                 ) -> np.ndarray:
    """(n, 4) int64 pixel rectangles x0, x1, y0, y1 (inclusive) covering the projections of point sets (n, k, 3);
    the whole image where a point is behind the near plane, empty (x0 > x1) where all are."""
    n, k = points.shape[:2]
    world = points.reshape(-1, 3) @ linear.T + offset
    xy, z = camera.project(world)
    xy, z = xy.reshape(n, k, 2), z.reshape(n, k)
    W, H = camera.width, camera.height
    boxes = np.empty((n, 4), dtype=np.int64)
    with np.errstate(invalid="ignore"):
        lo = np.floor(np.nanmin(np.where((z > near)[..., None], xy, np.inf), axis=1)) - 1
        hi = np.ceil(np.nanmax(np.where((z > near)[..., None], xy, -np.inf), axis=1)) + 1
    lo = np.nan_to_num(lo, nan=0, posinf=W + H, neginf=-1)
    hi = np.nan_to_num(hi, nan=0, posinf=W + H, neginf=-1)
    boxes[:, 0] = np.clip(lo[:, 0], 0, W)
    boxes[:, 1] = np.clip(hi[:, 0], -1, W - 1)
    boxes[:, 2] = np.clip(lo[:, 1], 0, H)
    boxes[:, 3] = np.clip(hi[:, 1], -1, H - 1)
    behind = (z <= near).any(axis=1) & (z > near).any(axis=1)
    boxes[behind] = (0, W - 1, 0, H - 1)
    boxes[(z <= near).all(axis=1)] = (1, 0, 1, 0)
    return boxes


def _bands(boxes: np.ndarray, height: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists (start (B + 1,), prism ids) of the prisms whose rectangle meets each band of BAND_ROWS rows."""
    n_bands = (height + BAND_ROWS - 1) // BAND_ROWS
    live = np.flatnonzero((boxes[:, 0] <= boxes[:, 1]) & (boxes[:, 2] <= boxes[:, 3]))
    b0, b1 = boxes[live, 2] // BAND_ROWS, boxes[live, 3] // BAND_ROWS
    counts = b1 - b0 + 1
    ids = np.repeat(live, counts)
    band = np.repeat(b0, counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    order = np.argsort(band, kind="stable")
    start = np.searchsorted(band[order], np.arange(n_bands + 1))
    return start.astype(np.int64), ids[order].astype(np.int64)


# -- tetrahedral approximation (the thesis's algorithm) ----------------------------------------------------


@njit(cache=True, parallel=True)
def _tetra_kernel(band_start: np.ndarray, band_prisms: np.ndarray, boxes: np.ndarray, pixel_to_dir: np.ndarray,
                  m_inv: np.ndarray, lam_o: np.ndarray, g_map: np.ndarray, tex_o: np.ndarray, ok: np.ndarray,
                  height: np.ndarray, samples: int, variable: bool, rate: float, min_samples: int,
                  max_samples: int, near: float, depth: np.ndarray, uv: np.ndarray, face: np.ndarray,
                  stats: np.ndarray) -> None:
    H = depth.shape[0]
    th, tw = height.shape
    entry_tol = 1e-7 * (np.abs(height).max() + 1e-30)
    for band in prange(len(band_start) - 1):
        r0 = band * BAND_ROWS
        r1 = min(r0 + BAND_ROWS, H) - 1
        for q in range(band_start[band], band_start[band + 1]):
            f = band_prisms[q]
            for y in range(max(boxes[f, 2], r0), min(boxes[f, 3], r1) + 1):
                for x in range(boxes[f, 0], boxes[f, 1] + 1):
                    stats[band, 0] += 1
                    dx = pixel_to_dir[0, 0] * x + pixel_to_dir[0, 1] * y + pixel_to_dir[0, 2]
                    dy = pixel_to_dir[1, 0] * x + pixel_to_dir[1, 1] * y + pixel_to_dir[1, 2]
                    dz = pixel_to_dir[2, 0] * x + pixel_to_dir[2, 1] * y + pixel_to_dir[2, 2]
                    for k in range(3):
                        if not ok[f, k]:
                            continue
                        t_in = near
                        t_out = np.inf
                        lsum_o = 0.0
                        lsum_d = 0.0
                        # and in the tetrahedron grown by TIE Σ|λ_o|: a ray lying in a face two tetrahedra share
                        # is outside both by rounding, and is searched in the grown ones instead (nearer hit wins)
                        grow = abs(1.0 - lam_o[f, k, 0] - lam_o[f, k, 1] - lam_o[f, k, 2])
                        for j in range(3):
                            grow += abs(lam_o[f, k, j])
                        grow *= TIE
                        g_in = near
                        g_out = np.inf
                        for j in range(4):
                            if j < 3:
                                a = lam_o[f, k, j]
                                b = m_inv[f, k, j, 0] * dx + m_inv[f, k, j, 1] * dy + m_inv[f, k, j, 2] * dz
                                lsum_o += a
                                lsum_d += b
                            else:
                                a = 1.0 - lsum_o
                                b = -lsum_d
                            if b > 0.0:
                                t_in = max(t_in, -a / b)
                                g_in = max(g_in, -(a + grow) / b)
                            elif b < 0.0:
                                t_out = min(t_out, -a / b)
                                g_out = min(g_out, -(a + grow) / b)
                            else:
                                if a < 0.0:
                                    t_out = -1.0
                                if a + grow < 0.0:
                                    g_out = -1.0
                        if not t_in < t_out:
                            t_in, t_out = g_in, g_out
                        if not t_in < t_out or t_in >= depth[y, x]:
                            continue
                        stats[band, 1] += 1
                        tu_d = g_map[f, k, 0, 0] * dx + g_map[f, k, 0, 1] * dy + g_map[f, k, 0, 2] * dz
                        tv_d = g_map[f, k, 1, 0] * dx + g_map[f, k, 1, 1] * dy + g_map[f, k, 1, 2] * dz
                        th_d = g_map[f, k, 2, 0] * dx + g_map[f, k, 2, 1] * dy + g_map[f, k, 2, 2] * dz
                        n = samples
                        if variable:
                            length = (t_out - t_in) * math.sqrt((tu_d * tw) ** 2 + (tv_d * th) ** 2)
                            n = min(max(math.ceil(rate * length) + 1, min_samples), max_samples)
                        step = (t_out - t_in) / (n - 1)
                        prev_g = 0.0
                        above = False
                        for s in range(n):
                            t = t_in + s * step
                            u = tex_o[f, k, 0] + t * tu_d
                            v = tex_o[f, k, 1] + t * tv_d
                            gval = tex_o[f, k, 2] + t * th_d - _height_at(height, u, v)
                            stats[band, 2] += 1
                            if gval > 0.0:
                                above = True
                                prev_g = gval
                                continue
                            if not above and (s > 0 or gval < -entry_tol):
                                continue  # entered below the surface: no surface faces the ray here
                            hit_t = t if s == 0 else t - step + step * prev_g / (prev_g - gval)
                            if hit_t < depth[y, x]:
                                depth[y, x] = hit_t
                                uv[y, x, 0] = tex_o[f, k, 0] + hit_t * tu_d
                                uv[y, x, 1] = tex_o[f, k, 1] + hit_t * tv_d
                                face[y, x] = f
                            break


# -- exact mode --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _invert_prism(px: float, py: float, pz: float, p: np.ndarray, nrm: np.ndarray, guess: np.ndarray) -> bool:
    """Newton: (b₁, b₂, h) with P(b) + h N(b) = (px, py, pz), starting from and written to ``guess``."""
    b1, b2, h = guess[0], guess[1], guess[2]
    for _ in range(30):
        j = np.empty((3, 3))
        r = np.empty(3)
        for c in range(3):
            e1 = p[1, c] - p[0, c]
            e2 = p[2, c] - p[0, c]
            f1 = nrm[1, c] - nrm[0, c]
            f2 = nrm[2, c] - nrm[0, c]
            j[c, 0] = e1 + h * f1
            j[c, 1] = e2 + h * f2
            j[c, 2] = nrm[0, c] + b1 * f1 + b2 * f2
            r[c] = p[0, c] + b1 * e1 + b2 * e2 + h * j[c, 2] - (px, py, pz)[c]
        det = (j[0, 0] * (j[1, 1] * j[2, 2] - j[1, 2] * j[2, 1]) - j[0, 1] * (j[1, 0] * j[2, 2] - j[1, 2] * j[2, 0])
               + j[0, 2] * (j[1, 0] * j[2, 1] - j[1, 1] * j[2, 0]))
        if det == 0.0:
            return False
        # Cramer's rule for j δ = r
        d0 = (r[0] * (j[1, 1] * j[2, 2] - j[1, 2] * j[2, 1]) - j[0, 1] * (r[1] * j[2, 2] - j[1, 2] * r[2])
              + j[0, 2] * (r[1] * j[2, 1] - j[1, 1] * r[2])) / det
        d1 = (j[0, 0] * (r[1] * j[2, 2] - j[1, 2] * r[2]) - r[0] * (j[1, 0] * j[2, 2] - j[1, 2] * j[2, 0])
              + j[0, 2] * (j[1, 0] * r[2] - r[1] * j[2, 0])) / det
        d2 = (j[0, 0] * (j[1, 1] * r[2] - r[1] * j[2, 1]) - j[0, 1] * (j[1, 0] * r[2] - r[1] * j[2, 0])
              + r[0] * (j[1, 0] * j[2, 1] - j[1, 1] * j[2, 0])) / det
        b1 -= d0
        b2 -= d1
        h -= d2
        if abs(d0) + abs(d1) < 1e-13 and abs(d2) < 1e-13 * (abs(h) + 1.0):
            break
    guess[0], guess[1], guess[2] = b1, b2, h
    return math.isfinite(b1) and math.isfinite(b2) and math.isfinite(h)


@njit(cache=True, inline="always")
def _exact_g(t: float, ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, p: np.ndarray,
             nrm: np.ndarray, tuv: np.ndarray, height: np.ndarray, guess: np.ndarray) -> float:
    """g = h − d(uv(b̂)) at ray parameter t (NaN where the inverse fails); ``guess`` holds (b₁, b₂, h)."""
    if not _invert_prism(ox + t * dx, oy + t * dy, oz + t * dz, p, nrm, guess):
        guess[0], guess[1], guess[2] = 1.0 / 3.0, 1.0 / 3.0, 0.0
        return math.nan
    c1 = max(guess[0], 0.0)
    c2 = max(guess[1], 0.0)
    c0 = max(1.0 - guess[0] - guess[1], 0.0)
    total = c0 + c1 + c2
    u = (c0 * tuv[0, 0] + c1 * tuv[1, 0] + c2 * tuv[2, 0]) / total
    v = (c0 * tuv[0, 1] + c1 * tuv[1, 1] + c2 * tuv[2, 1]) / total
    return guess[2] - _height_at(height, u, v)


@njit(cache=True, parallel=True)
def _exact_kernel(band_start: np.ndarray, band_prisms: np.ndarray, boxes: np.ndarray, pixel_to_dir: np.ndarray,
                  origin: np.ndarray, positions: np.ndarray, normals: np.ndarray, tex: np.ndarray,
                  bounds: np.ndarray, aabb: np.ndarray, height: np.ndarray, samples: int, near: float,
                  depth: np.ndarray, uv: np.ndarray, face: np.ndarray, stats: np.ndarray) -> None:
    H = depth.shape[0]
    ox, oy, oz = origin[0], origin[1], origin[2]
    for band in prange(len(band_start) - 1):
        r0 = band * BAND_ROWS
        r1 = min(r0 + BAND_ROWS, H) - 1
        guess = np.empty(3)
        keep = np.empty(3)
        for q in range(band_start[band], band_start[band + 1]):
            f = band_prisms[q]
            p, nrm, tuv = positions[f], normals[f], tex[f]
            tol = 1e-9 * (bounds[f, 1] - bounds[f, 0] + 1.0)
            for y in range(max(boxes[f, 2], r0), min(boxes[f, 3], r1) + 1):
                for x in range(boxes[f, 0], boxes[f, 1] + 1):
                    stats[band, 0] += 1
                    d = _pixel_direction(pixel_to_dir, x, y)
                    t_in = near
                    t_out = np.inf
                    for c in range(3):
                        o_c = (ox, oy, oz)[c]
                        if d[c] != 0.0:
                            ta = (aabb[f, 0, c] - o_c) / d[c]
                            tb = (aabb[f, 1, c] - o_c) / d[c]
                            t_in = max(t_in, min(ta, tb))
                            t_out = min(t_out, max(ta, tb))
                        elif o_c < aabb[f, 0, c] or o_c > aabb[f, 1, c]:
                            t_out = -1.0
                    if not t_in < t_out or t_in >= depth[y, x]:
                        continue
                    stats[band, 1] += 1
                    step = (t_out - t_in) / (samples - 1)
                    guess[0], guess[1], guess[2] = 1.0 / 3.0, 1.0 / 3.0, 0.0
                    prev_t = t_in
                    prev_g = math.nan
                    for s in range(samples):
                        t = t_in + s * step
                        gval = _exact_g(t, ox, oy, oz, d[0], d[1], d[2], p, nrm, tuv, height, guess)
                        stats[band, 2] += 1
                        if prev_g > 0.0 and gval <= 0.0:
                            keep[:] = guess
                            # Illinois regula falsi on [prev_t, t], g(prev_t) > 0 ≥ g(t)
                            a_t, a_g, b_t, b_g = prev_t, prev_g, t, gval
                            side = 0
                            for _ in range(EXACT_ITERATIONS):
                                m_t = b_t - b_g * (b_t - a_t) / (b_g - a_g) if b_g != a_g else 0.5 * (a_t + b_t)
                                m_g = _exact_g(m_t, ox, oy, oz, d[0], d[1], d[2], p, nrm, tuv, height, guess)
                                stats[band, 2] += 1
                                if not math.isfinite(m_g):
                                    break
                                if m_g > 0.0:
                                    a_t, a_g = m_t, m_g
                                    if side == 1:
                                        b_g *= 0.5
                                    side = 1
                                else:
                                    b_t, b_g = m_t, m_g
                                    if side == -1:
                                        a_g *= 0.5
                                    side = -1
                                if b_t - a_t < 1e-12 * (b_t + 1.0) or abs(m_g) < tol:
                                    break
                            hit_t = b_t if abs(b_g) <= abs(a_g) else a_t
                            _exact_g(hit_t, ox, oy, oz, d[0], d[1], d[2], p, nrm, tuv, height, guess)
                            b1, b2, h = guess[0], guess[1], guess[2]
                            eps = 1e-7
                            if (b1 >= -eps and b2 >= -eps and b1 + b2 <= 1.0 + eps
                                    and bounds[f, 0] - eps <= h <= bounds[f, 1] + eps and hit_t < depth[y, x]):
                                depth[y, x] = hit_t
                                b0 = 1.0 - b1 - b2
                                uv[y, x, 0] = b0 * tuv[0, 0] + b1 * tuv[1, 0] + b2 * tuv[2, 0]
                                uv[y, x, 1] = b0 * tuv[0, 1] + b1 * tuv[1, 1] + b2 * tuv[2, 1]
                                face[y, x] = f
                                break
                            guess[:] = keep
                        prev_t = t
                        prev_g = gval


# -- public entry points -----------------------------------------------------------------------------------


def raycast_displaced(dmap: DisplacementMap, camera: Camera, transform: np.ndarray | None = None,
                      options: RaycastOptions | None = None) -> DisplacedFrame:
    """Ray cast the displaced surface of ``dmap`` (object frame; ``transform`` 4×4 object → world) in
    ``camera``: the tetrahedral approximation of §5.2.2, or the exact surface with ``options.exact``."""
    options = options or RaycastOptions()
    mesh = dmap.base
    if mesh.uvs is None or mesh.normals is None:
        raise ValueError("the displacement map's base mesh needs uvs and normals")
    linear, offset = object_frame(transform)
    origin, pixel_to_dir = ray_setup(camera, linear, offset)
    height = np.ascontiguousarray(dmap.height, dtype=np.float64)
    bounds = volume_bounds(dmap, options.tight)
    p = np.asarray(mesh.positions, np.float64)
    n = np.asarray(mesh.normals, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    prism = np.concatenate([p[faces] + bounds[:, :1, None] * n[faces], p[faces] + bounds[:, 1:, None] * n[faces]],
                           axis=1)
    boxes = _pixel_boxes(prism, camera, linear, offset, options.near)
    band_start, band_prisms = _bands(boxes, camera.height)
    H, W = camera.height, camera.width
    depth = np.full((H, W), np.inf)
    uv = np.zeros((H, W, 2))
    face = np.full((H, W), -1, dtype=np.int32)
    stats = np.zeros((len(band_start) - 1, 3), dtype=np.int64)
    if options.exact:
        aabb = np.stack([prism.min(axis=1), prism.max(axis=1)], axis=1)
        pad = 1e-9 * (np.abs(aabb).max() + 1.0)
        aabb[:, 0] -= pad
        aabb[:, 1] += pad
        tex = np.asarray(mesh.uvs, np.float64)[faces]
        _exact_kernel(band_start, band_prisms, boxes, pixel_to_dir, origin, np.ascontiguousarray(p[faces]),
                      np.ascontiguousarray(n[faces]), np.ascontiguousarray(tex), np.ascontiguousarray(bounds),
                      np.ascontiguousarray(aabb), height, options.exact_samples, options.near, depth, uv, face, stats)
    else:
        X, m_inv, g_map, tex0, ok = tetrahedron_maps(dmap, bounds)
        rel = origin - X[..., 0, :]
        lam_o = np.einsum("fkij,fkj->fki", m_inv, rel)
        tex_o = tex0 + np.einsum("fkij,fkj->fki", g_map, rel)
        _tetra_kernel(band_start, band_prisms, boxes, pixel_to_dir, np.ascontiguousarray(m_inv),
                      np.ascontiguousarray(lam_o), np.ascontiguousarray(g_map), np.ascontiguousarray(tex_o), ok,
                      height, options.samples, options.variable, options.samples_per_texel, options.min_samples,
                      options.max_samples, options.near, depth, uv, face, stats)
    totals = stats.sum(axis=0)
    counts = {"pixels": int(totals[0]), "segments": int(totals[1]), "samples": int(totals[2])}
    return finish_frame(dmap.normals, depth, uv, face, linear, counts)


@njit(cache=True, parallel=True)
def _planar_kernel(box: np.ndarray, pixel_to_dir: np.ndarray, origin: np.ndarray, height: np.ndarray,
                   scale: float, samples: int, near: float, depth: np.ndarray, uv: np.ndarray,
                   stats: np.ndarray) -> None:
    entry_tol = 1e-7 * (scale + 1e-30)
    top = (1.0, 1.0, scale)
    for y in prange(box[2], box[3] + 1):
        for x in range(box[0], box[1] + 1):
            stats[y, 0] += 1
            d = _pixel_direction(pixel_to_dir, x, y)
            t_in = near
            t_out = np.inf
            for c in range(3):
                if d[c] != 0.0:
                    ta = (0.0 - origin[c]) / d[c]
                    tb = (top[c] - origin[c]) / d[c]
                    t_in = max(t_in, min(ta, tb))
                    t_out = min(t_out, max(ta, tb))
                elif origin[c] < 0.0 or origin[c] > top[c]:
                    t_out = -1.0
            if not t_in < t_out:
                continue
            stats[y, 1] += 1
            step = (t_out - t_in) / (samples - 1)
            above = False
            prev_g = 0.0
            for s in range(samples):
                t = t_in + s * step
                gval = origin[2] + t * d[2] - scale * _height_at(height, origin[0] + t * d[0], origin[1] + t * d[1])
                stats[y, 2] += 1
                if gval > 0.0:
                    above = True
                    prev_g = gval
                    continue
                if not above and (s > 0 or gval < -entry_tol):
                    continue
                hit_t = t if s == 0 else t - step + step * prev_g / (prev_g - gval)
                depth[y, x] = hit_t
                uv[y, x, 0] = origin[0] + hit_t * d[0]
                uv[y, x, 1] = origin[1] + hit_t * d[1]
                break


def raycast_planar(height: np.ndarray, scale: float, rect_transform: np.ndarray, camera: Camera,
                   n_samples: int = 32, near: float = 1e-6) -> DisplacedFrame:
    """The §5.2.1 algorithm for one rectangle: ``height`` H×W in [0, 1] (displacement s·height along the
    normal), local (u, v, w) → world by the affine 4×4 ``rect_transform``, ``n_samples`` samples per ray
    (ends included). Normals: the covector normal of :func:`planar_normals` mapped by L⁻ᵀ; ``face`` is 0."""
    linear, offset, origin, pixel_to_dir, corners = planar_setup(scale, rect_transform, camera, n_samples)
    hmap = np.ascontiguousarray(height, dtype=np.float64)
    box = _pixel_boxes(corners[None], camera, linear, offset, near)[0]
    H, W = camera.height, camera.width
    depth = np.full((H, W), np.inf)
    uv = np.zeros((H, W, 2))
    stats = np.zeros((H, 3), dtype=np.int64)
    if box[0] <= box[1] and box[2] <= box[3]:
        _planar_kernel(box, pixel_to_dir, origin, hmap, float(scale), int(n_samples), near, depth, uv, stats)
    face = np.where(np.isfinite(depth), 0, -1).astype(np.int32)
    totals = stats.sum(axis=0)
    counts = {"pixels": int(totals[0]), "segments": int(totals[1]), "samples": int(totals[2])}
    return finish_frame(planar_normals(hmap, float(scale)), depth, uv, face, linear, counts)




class SoftwareTetra:
    """The ``software-tetra`` technique: :func:`raycast_displaced` with tight volumes and variable sampling."""

    def __init__(self, ctx: object = None) -> None:  # a CPU technique: any GL context offered is unused
        pass

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None) -> DisplacedFrame:
        return raycast_displaced(dmap, camera, options=INTERACTIVE)  # the caller colours the hits

    def release(self) -> None:
        pass
