"""Z-buffered triangle rasterization: what a camera sees of a mesh — for warping photos into texture space,
for silhouette checks, and as the visibility pass of the CPU reference renderer.

Camera convention (:mod:`strata.core.camera`): x_c = R X + t, homogeneous pixel h = K x_c, pixel
u = h_xy / h_z, pixel centres at integer coordinates. A pixel is covered by a triangle when its centre lies
inside the triangle's projection; of the triangles covering it, the one with the smallest camera depth z wins
(ties: the first in face order).

Clipping. Every vertex is classified against five planes in homogeneous pixel space: the near plane
h_z ≥ near and a guard band u ∈ [-½ - G, W - ½ + G], v ∈ [-½ - G, H - ½ + G] with G = max(W, H) pixels, i.e.
h_x - u_min h_z ≥ 0, u_max h_z - h_x ≥ 0 and likewise for y. Together these imply h_z > 0, so nothing behind
the camera is ever projected. A triangle with all three vertices outside one plane is dropped; one with any
vertex outside is clipped against all five planes (Sutherland–Hodgman), each crossing of an edge computed
from its inside end toward its outside end, so two triangles sharing an edge clip it to the very same points.
The convex polygon left over is drawn as a triangle fan. The guard band lies outside the image, so it changes
no pixel; it bounds every coordinate so that the fixed-point arithmetic below is exact.

Coverage. Projected vertices are snapped to fixed point (1/256 pixel) and the edge functions
E_ab(p) = (b - a) × (p - a) are evaluated in exact integer arithmetic, so a shared edge yields exactly
opposite values in its two triangles. A pixel centre p is inside when s·E(p) > 0 for all three directed edges,
s being the sign of the triangle's area (both windings are drawn). A centre exactly on an edge or a vertex
belongs to the triangle that contains p + δ·(1, ε) for infinitesimal 0 < ε ≪ δ: on an edge with E(p) = 0 it
counts when s·(a_y - b_y) > 0, or, for a horizontal edge, when s·(b_x - a_x) > 0 (a top-left rule for y-down
images). A mesh that tiles part of the image thus covers every pixel centre in it exactly once: no cracks and
no double hits along shared edges or at shared vertices.

Depth and barycentrics are taken from the unclipped triangle X_0, X_1, X_2 in camera space, so they are exact
(perspective-correct) whatever the clipping did. With n = (X_1 - X_0) × (X_2 - X_0), d = n·X_0,
c_1 = X_2 × X_0 and c_2 = X_0 × X_1, the camera point seen along the ray r = K⁻¹(u, v, 1) of pixel (u, v) is
P = (d / n·r) r, so z = d / (n·r) and b_i = det[X_0..P..X_2] / det[X_0, X_1, X_2] = (c_i·r) / (n·r) (P in
place of X_i). Since r is affine in (u, v), 1/z and b_i/z are affine in screen space; z itself is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from strata.core.camera import Camera

SUBPIXEL_BITS = 8
_ONE = 1 << SUBPIXEL_BITS
_N_PLANES = 5
# Each clipping plane adds a vertex to a convex polygon; rounding can at worst double the count per plane.
_MAX_POLY = 3 << _N_PLANES


@dataclass(frozen=True, eq=False)
class Raster:
    """Per-pixel visibility of a mesh in one camera.

    ``depth``: H×W float32 camera z of the visible surface, +inf where empty. ``face``: H×W int32 index of the
    visible face, -1 where empty. ``bary``: H×W×2 float32 perspective-correct barycentric coordinates
    (b_1, b_2) of the pixel centre in that face (b_0 = 1 - b_1 - b_2), 0 where empty.
    """

    depth: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """H×W bool, True where some face covers the pixel centre."""
        return self.face >= 0


def rasterize(vertices: np.ndarray, faces: np.ndarray, camera: Camera, near: float = 1e-6) -> Raster:
    """Rasterize triangles ``faces`` (m, 3) over ``vertices`` (n, 3, world) in ``camera``.

    ``near`` (camera z, world units, > 0) is the near clipping plane.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {V.shape}")
    if not np.isfinite(V).all():
        raise ValueError("vertices contain a non-finite coordinate")
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and not np.issubdtype(F.dtype, np.integer)):
        raise ValueError(f"faces must be integers of shape (m, 3), got {F.dtype} {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise ValueError(f"face indices must lie in [0, {len(V)})")
    if not near > 0:
        raise ValueError(f"near must be positive, got {near}")
    W, H = camera.width, camera.height
    depth = np.full((H, W), np.inf)
    face = np.full((H, W), -1, dtype=np.int32)
    bary = np.zeros((H, W, 2), dtype=np.float32)
    kinv_t = np.ascontiguousarray(np.linalg.inv(camera.K).T)
    _rasterize_kernel(np.ascontiguousarray(V), F.astype(np.int64), camera.R, camera.t, camera.K, kinv_t, float(near),
                      float(max(W, H)), depth, face, bary)
    return Raster(depth.astype(np.float32), face, bary)


@njit(cache=True)
def _plane_distance(plane: int, p: np.ndarray, near: float, bounds: np.ndarray) -> float:
    """Signed distance (≥ 0 inside) of homogeneous pixel ``p`` to clipping plane ``plane``."""
    if plane == 0:
        return p[2] - near
    if plane == 1:
        return p[0] - bounds[0] * p[2]
    if plane == 2:
        return bounds[1] * p[2] - p[0]
    if plane == 3:
        return p[1] - bounds[2] * p[2]
    return bounds[3] * p[2] - p[1]


@njit(cache=True)
def _clip(poly: np.ndarray, scratch: np.ndarray, count: int, near: float, bounds: np.ndarray) -> int:
    """Clip the convex polygon ``poly[:count]`` against all planes in place; return the new vertex count."""
    for plane in range(_N_PLANES):
        out = 0
        for k in range(count):
            a = poly[k]
            b = poly[(k + 1) % count]
            da = _plane_distance(plane, a, near, bounds)
            db = _plane_distance(plane, b, near, bounds)
            if da >= 0:
                scratch[out] = a
                out += 1
            if (da >= 0) != (db >= 0):
                if da >= 0:
                    t = da / (da - db)
                    scratch[out] = a + t * (b - a)
                else:
                    t = db / (db - da)
                    scratch[out] = b + t * (a - b)
                out += 1
        count = out
        poly[:count] = scratch[:count]
        if count < 3:
            return 0
    return count


@njit(cache=True)
def _snap(p: np.ndarray) -> tuple[int, int]:
    """Homogeneous pixel → fixed-point pixel coordinates (units of 1/256 pixel)."""
    return (np.int64(np.floor(p[0] / p[2] * _ONE + 0.5)), np.int64(np.floor(p[1] / p[2] * _ONE + 0.5)))


@njit(cache=True)
def _edge(ax: int, ay: int, bx: int, by: int, s: int, x: int, y: int) -> tuple[int, int, int]:
    """Biased edge function s·E_ab at fixed-point (x, y) (≥ 0 means inside) and its steps per pixel in x, y."""
    dx = bx - ax
    dy = by - ay
    preferred = -dy if dy != 0 else dx
    bias = 0 if s * preferred > 0 else 1
    return s * (dx * (y - ay) - dy * (x - ax)) - bias, -s * dy * _ONE, s * dx * _ONE


@njit(cache=True)
def _fill(ax: int, ay: int, bx: int, by: int, cx: int, cy: int, f: int, coef: np.ndarray,
          depth: np.ndarray, face: np.ndarray, bary: np.ndarray) -> None:
    """Z-buffer the fixed-point triangle (a, b, c) of face ``f`` with plane coefficients ``coef``."""
    area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    if area == 0:
        return
    s = 1 if area > 0 else -1
    height, width = depth.shape
    x0 = max(-((-min(ax, bx, cx)) >> SUBPIXEL_BITS), 0)
    x1 = min(max(ax, bx, cx) >> SUBPIXEL_BITS, width - 1)
    y0 = max(-((-min(ay, by, cy)) >> SUBPIXEL_BITS), 0)
    y1 = min(max(ay, by, cy) >> SUBPIXEL_BITS, height - 1)
    if x0 > x1 or y0 > y1:
        return
    X, Y = x0 * _ONE, y0 * _ONE
    r0, sx0, sy0 = _edge(bx, by, cx, cy, s, X, Y)
    r1, sx1, sy1 = _edge(cx, cy, ax, ay, s, X, Y)
    r2, sx2, sy2 = _edge(ax, ay, bx, by, s, X, Y)
    for py in range(y0, y1 + 1):
        w0, w1, w2 = r0, r1, r2
        v = float(py)
        for px in range(x0, x1 + 1):
            if (w0 | w1 | w2) >= 0:
                u = float(px)
                den = coef[6] * u + coef[7] * v + coef[8]
                z = coef[9] / den
                if z < depth[py, px]:
                    depth[py, px] = z
                    face[py, px] = f
                    bary[py, px, 0] = (coef[0] * u + coef[1] * v + coef[2]) / den
                    bary[py, px, 1] = (coef[3] * u + coef[4] * v + coef[5]) / den
            w0 += sx0
            w1 += sx1
            w2 += sx2
        r0 += sy0
        r1 += sy1
        r2 += sy2


@njit(cache=True)
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _plane_coefficients(X0: np.ndarray, X1: np.ndarray, X2: np.ndarray, kinv_t: np.ndarray,
                        coef: np.ndarray) -> None:
    """coef = [K⁻ᵀc_1, K⁻ᵀc_2, K⁻ᵀn, d]: numerators of b_1, b_2 and the denominator n·r as affine maps of (u, v, 1).

    Uses c_1 = X_2 × X_0 = (X_2 - X_0) × X_0 and c_2 = X_0 × X_1 = X_0 × (X_1 - X_0), which round less.
    """
    x, y, z = X0[0], X0[1], X0[2]
    e1x, e1y, e1z = X1[0] - x, X1[1] - y, X1[2] - z
    e2x, e2y, e2z = X2[0] - x, X2[1] - y, X2[2] - z
    vectors = (_cross(e2x, e2y, e2z, x, y, z), _cross(x, y, z, e1x, e1y, e1z), _cross(e1x, e1y, e1z, e2x, e2y, e2z))
    for k in range(3):
        c = vectors[k]
        for i in range(3):
            coef[3 * k + i] = kinv_t[i, 0] * c[0] + kinv_t[i, 1] * c[1] + kinv_t[i, 2] * c[2]
    n = vectors[2]
    coef[9] = n[0] * x + n[1] * y + n[2] * z


@njit(cache=True)
def _rasterize_kernel(V: np.ndarray, faces: np.ndarray, R: np.ndarray, t: np.ndarray, K: np.ndarray,
                      kinv_t: np.ndarray, near: float, guard: float, depth: np.ndarray, face: np.ndarray,
                      bary: np.ndarray) -> None:
    height, width = depth.shape
    bounds = np.array([-0.5 - guard, width - 0.5 + guard, -0.5 - guard, height - 0.5 + guard])
    n = V.shape[0]
    xc = np.empty((n, 3))  # camera coordinates R X + t
    h = np.empty((n, 3))  # homogeneous pixels K x_c
    outcodes = np.zeros(n, dtype=np.int64)
    snapped = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        for r in range(3):
            xc[i, r] = R[r, 0] * V[i, 0] + R[r, 1] * V[i, 1] + R[r, 2] * V[i, 2] + t[r]
        for r in range(3):
            h[i, r] = K[r, 0] * xc[i, 0] + K[r, 1] * xc[i, 1] + K[r, 2] * xc[i, 2]
        for plane in range(_N_PLANES):
            if _plane_distance(plane, h[i], near, bounds) < 0:
                outcodes[i] |= 1 << plane
        if outcodes[i] == 0:
            snapped[i, 0], snapped[i, 1] = _snap(h[i])
    poly = np.empty((_MAX_POLY, 3))
    scratch = np.empty((_MAX_POLY, 3))
    fixed = np.empty((_MAX_POLY, 2), dtype=np.int64)
    coef = np.empty(10)
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        c0, c1, c2 = outcodes[i0], outcodes[i1], outcodes[i2]
        if c0 & c1 & c2:
            continue
        if c0 | c1 | c2:
            poly[0] = h[i0]
            poly[1] = h[i1]
            poly[2] = h[i2]
            count = _clip(poly, scratch, 3, near, bounds)
            for k in range(count):  # kept vertices snap exactly as in ``snapped``: same function, same input
                fixed[k, 0], fixed[k, 1] = _snap(poly[k])
        else:
            count = 3
            for k in range(3):
                fixed[k, 0] = snapped[faces[f, k], 0]
                fixed[k, 1] = snapped[faces[f, k], 1]
        if count < 3:
            continue
        _plane_coefficients(xc[i0], xc[i1], xc[i2], kinv_t, coef)
        for k in range(1, count - 1):
            _fill(fixed[0, 0], fixed[0, 1], fixed[k, 0], fixed[k, 1], fixed[k + 1, 0], fixed[k + 1, 1], f, coef,
                  depth, face, bary)
