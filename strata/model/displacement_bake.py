"""Displacement maps baked from a high-resolution mesh onto a coarse base mesh: the meso tier (thesis §5.2, §5.3).

**Surface.** The base mesh carries texture coordinates (an atlas) and unit per-vertex normals nᵢ (area-weighted,
welded across chart seams so the displaced surface stays closed). At a point of a base triangle with
barycentrics b, P(u, v) = Σ bᵢ pᵢ and the displacement direction is the *linearly*
interpolated normal N(u, v) = Σ bᵢ nᵢ, deliberately **not renormalized** (|N| ≤ 1 inside a triangle): this is
the linear interpolation §5.2.2 assumes, so that a triangle's displacement volume splits into tetrahedra with
a linear map to texture space. The displaced surface is S(u, v) = P(u, v) + d(u, v) N(u, v), and the height
image stores d per texel in model units (signed: the thesis's [0, s] range is the same map shifted by its
minimum). ``scale`` = max |d| is the global half-thickness of the displacement volume.

**Baking.** Each atlas texel whose centre lies in a base triangle (:func:`surface_map`) casts the line
P + t N, t ∈ [−T, T] with T = max_distance / |N|, against the high-resolution mesh, and keeps the hit with
the smallest |t| (so d = t). Smallest |t| rather than the outermost hit: the nearest crossing is the surface
the base point stands for; an outermost hit would jump across thin parts (ears) to a far sheet. The lines
are traced through a **uniform grid** over the high mesh's triangles (cells about one triangle wide, each
listing the triangles whose bounding box overlaps it), walked cell by cell with a 3D DDA
(Amanatides–Woo) from t = 0 outward in each direction, with Möller–Trumbore triangle tests; a direction stops
at the first cell whose nearest hit lies inside it. The normal map holds the high mesh's area-weighted vertex
normals interpolated at the hit (renormalized), in the model frame.

Texels no line hits (holes in the scan) take d and the normal of the nearest hit texel in 3D, as the
texture warp does for unseen texels; the space between charts is filled by :func:`fill_gutters`, so bilinear
sampling at chart borders stays on the surface.

**Tight volumes (§5.4.2).** ``face_range`` holds per base triangle the min and max of d over the texels
within √2 texels of it in texture space: its own texels plus the one-texel rim a bilinear look-up inside it
can blend (the "one texel's worth of slope"), so the range bounds the sampled surface, not only the samples.

**Defaults and refusals.** T defaults to max(5 % of the high mesh's bounding-box diagonal, 1.5 × the largest
distance from a base vertex to the high surface). The base is refused when that distance exceeds 10 % of the
diagonal (the meshes are not two versions of one object), when an edge is shared by more than two triangles
(non-manifold), and when it has no UVs and cannot be atlased.

**LOD (§5.3).** Baking a finer version of an object onto a coarser one *is* the LOD use: the coarse mesh
plus the map renders the fine surface with correct silhouettes. Baking a smooth surface (an icosphere of
level 5) onto an icosphere of level 1 gives a map whose displaced surface lies on the sphere
(tests/model/test_displacement.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numba import njit, prange
from scipy.spatial import cKDTree

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.atlas import build_atlas
from strata.model.orientation import welded_vertex_normals
from strata.model.texture_warp import SurfaceMap, fill_gutters, surface_map

DEFAULT_REACH = 0.05  # default max_distance as a fraction of the high mesh's bounding-box diagonal
FAR_LIMIT = 0.10  # refuse when a base vertex is farther than this fraction of the diagonal from the high mesh
SLIP = 3.0  # a hit farther along the line than this many times the nearest surface vertex is another sheet's
BAKE_BYTES_PER_TEXEL = 256  # peak memory of a bake per texel of the texture (measured: about 250 at 1024²)


@dataclass(frozen=True, eq=False)
class DisplacementMap:
    """A base mesh and, over its atlas, the displacement d (H×W float32, model units along the unnormalized
    interpolated normal), the high surface's unit normals (H×W×3) and per-triangle (min, max) of d."""

    base: TriangleMesh
    height: np.ndarray
    normals: np.ndarray
    face_range: np.ndarray
    hit_fraction: float = 1.0
    bake_seconds: float = 0.0
    distance: float = 0.0  # largest distance from a base vertex to the high surface

    @property
    def scale(self) -> float:
        """max |d|: the half-thickness of the displacement volume."""
        return float(np.abs(self.height).max())

    @property
    def size(self) -> tuple[int, int]:
        return self.height.shape[0], self.height.shape[1]

    def surface_at(self, faces: np.ndarray, bary: np.ndarray, d: np.ndarray) -> np.ndarray:
        """S = P + d N at barycentrics ``bary`` (n, 3) of base ``faces`` (n,) with displacements ``d`` (n,)."""
        corners = self.base.faces[faces]
        p = np.einsum("ni,nij->nj", bary, self.base.positions.astype(np.float64)[corners])
        n = np.einsum("ni,nij->nj", bary, self.base.normals.astype(np.float64)[corners])
        return p + d[:, None] * n


# ---------------------------------------------------------------------------------------------------- grid


@njit(cache=True)
def _cell_box(tri_lo, tri_hi, f, origin, cell, dims):
    """The grid cells (inclusive index ranges per axis) that triangle f's bounding box overlaps."""
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for a in range(3):
        lo[a] = min(max(math.floor((tri_lo[f, a] - origin[a]) / cell), 0), dims[a] - 1)
        hi[a] = min(max(math.floor((tri_hi[f, a] - origin[a]) / cell), 0), dims[a] - 1)
    return lo, hi


@njit(cache=True)
def _grid_counts(tri_lo, tri_hi, origin, cell, dims):
    counts = np.zeros(dims[0] * dims[1] * dims[2] + 1, np.int64)
    for f in range(tri_lo.shape[0]):
        lo, hi = _cell_box(tri_lo, tri_hi, f, origin, cell, dims)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    counts[(i * dims[1] + j) * dims[2] + k + 1] += 1
    return counts


@njit(cache=True)
def _grid_fill(tri_lo, tri_hi, origin, cell, dims, start):
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int32)
    for f in range(tri_lo.shape[0]):
        lo, hi = _cell_box(tri_lo, tri_hi, f, origin, cell, dims)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    c = (i * dims[1] + j) * dims[2] + k
                    items[fill[c]] = f
                    fill[c] += 1
    return items


@njit(cache=True)
def _hit_triangle(o, d, a, b, c):
    """Möller–Trumbore: (t, u, v) of the line o + t d through triangle abc, t = nan when it misses."""
    e1 = b - a
    e2 = c - a
    px = d[1] * e2[2] - d[2] * e2[1]
    py = d[2] * e2[0] - d[0] * e2[2]
    pz = d[0] * e2[1] - d[1] * e2[0]
    det = e1[0] * px + e1[1] * py + e1[2] * pz
    scale = math.sqrt((e1 @ e1) * (e2 @ e2) * (d @ d))
    if abs(det) <= 1e-12 * scale:
        return np.nan, 0.0, 0.0
    inv = 1.0 / det
    s = o - a
    u = (s[0] * px + s[1] * py + s[2] * pz) * inv
    if u < -1e-9 or u > 1 + 1e-9:
        return np.nan, 0.0, 0.0
    qx = s[1] * e1[2] - s[2] * e1[1]
    qy = s[2] * e1[0] - s[0] * e1[2]
    qz = s[0] * e1[1] - s[1] * e1[0]
    v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
    if v < -1e-9 or u + v > 1 + 1e-9:
        return np.nan, 0.0, 0.0
    t = (e2[0] * qx + e2[1] * qy + e2[2] * qz) * inv
    return t, u, v


@njit(cache=True)
def _march(o, d, tmax, V, F, origin, cell, dims, start, items):
    """First hit with t ∈ [0, tmax] of o + t d, walking the grid cells from t = 0: (t, face, u, v), face −1."""
    t0 = 0.0
    t1 = tmax
    for a in range(3):  # clip the segment to the grid's box (slabs)
        lo = origin[a]
        hi = origin[a] + dims[a] * cell
        if abs(d[a]) < 1e-300:
            if o[a] < lo or o[a] > hi:
                return np.nan, -1, 0.0, 0.0
        else:
            ta = (lo - o[a]) / d[a]
            tb = (hi - o[a]) / d[a]
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
    if t0 > t1:
        return np.nan, -1, 0.0, 0.0
    idx = np.empty(3, np.int64)
    step = np.empty(3, np.int64)
    tnext = np.empty(3)
    tdelta = np.empty(3)
    for a in range(3):
        x = o[a] + t0 * d[a]
        idx[a] = min(max(math.floor((x - origin[a]) / cell), 0), dims[a] - 1)
        if d[a] > 0:
            step[a] = 1
            tnext[a] = (origin[a] + (idx[a] + 1) * cell - o[a]) / d[a]
            tdelta[a] = cell / d[a]
        elif d[a] < 0:
            step[a] = -1
            tnext[a] = (origin[a] + idx[a] * cell - o[a]) / d[a]
            tdelta[a] = -cell / d[a]
        else:
            step[a] = 0
            tnext[a] = np.inf
            tdelta[a] = np.inf
    while True:
        c = (idx[0] * dims[1] + idx[1]) * dims[2] + idx[2]
        texit = min(tnext[0], min(tnext[1], tnext[2]))
        best_t = np.inf
        best_f = -1
        best_u = 0.0
        best_v = 0.0
        for s in range(start[c], start[c + 1]):
            f = items[s]
            t, u, v = _hit_triangle(o, d, V[F[f, 0]], V[F[f, 1]], V[F[f, 2]])
            if t == t and 0.0 <= t <= tmax and t < best_t:
                best_t, best_f, best_u, best_v = t, f, u, v
        # a triangle listed here may be hit beyond this cell, before a triangle of a later cell: accept only
        # hits inside the cell (with a small margin)
        if best_f >= 0 and best_t <= texit + 1e-9 * cell:
            return best_t, best_f, best_u, best_v
        if texit > t1:
            return np.nan, -1, 0.0, 0.0
        a = 0
        if tnext[1] < tnext[a]:
            a = 1
        if tnext[2] < tnext[a]:
            a = 2
        idx[a] += step[a]
        if idx[a] < 0 or idx[a] >= dims[a]:
            return np.nan, -1, 0.0, 0.0
        tnext[a] += tdelta[a]


@njit(cache=True, parallel=True)
def _cast(P, N, reach, V, F, origin, cell, dims, start, items):
    n = P.shape[0]
    out_t = np.full(n, np.nan)
    out_f = np.full(n, -1, np.int64)
    out_uv = np.zeros((n, 2))
    for i in prange(n):
        length = math.sqrt(N[i] @ N[i])
        if length < 1e-12:
            continue
        tmax = reach / length
        tp, fp, up, vp = _march(P[i], N[i], tmax, V, F, origin, cell, dims, start, items)
        tn, fn, un, vn = _march(P[i], -N[i], tmax, V, F, origin, cell, dims, start, items)
        if fp >= 0 and (fn < 0 or tp <= tn):
            out_t[i], out_f[i], out_uv[i, 0], out_uv[i, 1] = tp, fp, up, vp
        elif fn >= 0:
            out_t[i], out_f[i], out_uv[i, 0], out_uv[i, 1] = -tn, fn, un, vn
    return out_t, out_f, out_uv


@dataclass(frozen=True, eq=False)
class TriangleGrid:
    """A uniform grid over a mesh's triangles: cell c lists ``items[start[c]:start[c + 1]]``."""

    vertices: np.ndarray
    faces: np.ndarray
    origin: np.ndarray
    cell: float
    dims: np.ndarray
    start: np.ndarray
    items: np.ndarray

    @classmethod
    def build(cls, mesh: TriangleMesh, per_cell: float = 1.0) -> TriangleGrid:
        V = mesh.positions.astype(np.float64)
        F = mesh.faces.astype(np.int64)
        tri = V[F]
        tri_lo, tri_hi = tri.min(axis=1), tri.max(axis=1)
        lo, hi = V.min(axis=0), V.max(axis=0)
        extent = np.maximum(hi - lo, 1e-9 * max(float(np.max(hi - lo)), 1e-30))
        # about len(F) / per_cell cells over the box, but cells no smaller than the median triangle
        cell = float(np.cbrt(np.prod(extent) * per_cell / len(F)))
        cell = max(cell, float(np.median(np.max(tri_hi - tri_lo, axis=1))))
        dims = np.maximum(np.ceil(extent / cell).astype(np.int64), 1)
        origin = lo - 0.5 * (dims * cell - extent)
        counts = _grid_counts(tri_lo, tri_hi, origin, cell, dims)
        start = np.cumsum(counts)
        items = _grid_fill(tri_lo, tri_hi, origin, cell, dims, start)
        return cls(V, F, origin, cell, dims, start, items)

    def cast(self, points: np.ndarray, directions: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray,
                                                                                         np.ndarray]:
        """Nearest hits (smallest |t|) of points + t·directions, |t·directions| ≤ reach: t (nan on a miss),
        face (−1) and the barycentrics (u, v) of corners 1 and 2."""
        return _cast(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(directions, np.float64),
                     float(reach), self.vertices, self.faces, self.origin, self.cell, self.dims, self.start,
                     self.items)


# ---------------------------------------------------------------------------------------------------- checks


def nonmanifold_edges(faces: np.ndarray) -> int:
    """How many edges more than two triangles share."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts > 2).sum())


def surface_distance(points: np.ndarray, mesh: TriangleMesh) -> np.ndarray:
    """Distance from each point to the mesh's surface (closest point on its triangles, by trimesh)."""
    import trimesh.proximity
    from trimesh import Trimesh

    tm = Trimesh(mesh.positions.astype(np.float64), mesh.faces, process=False)
    _, distance, _ = trimesh.proximity.closest_point_naive(tm, np.asarray(points, np.float64)) \
        if len(tm.faces) * len(points) <= 2e6 else _closest_by_candidates(tm, np.asarray(points, np.float64))
    return np.asarray(distance)


def _closest_by_candidates(tm, points: np.ndarray) -> tuple[None, np.ndarray, None]:
    """Exact closest-point distances for many triangles: a triangle can be the closest only if its nearest
    vertex-free bound (centroid distance − circumradius bound) beats the best candidate found so far."""
    from trimesh.triangles import closest_point

    tri = tm.triangles
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    tree = cKDTree(centre)
    out = np.empty(len(points))
    k = 16
    _, near = tree.query(points, k=min(k, len(tri)))
    near = np.atleast_2d(near)
    for i, p in enumerate(points):
        cand = near[i]
        best = np.linalg.norm(closest_point(tri[cand], np.repeat(p[None], len(cand), 0)) - p, axis=1).min()
        more = tree.query_ball_point(p, best + radius.max())
        if len(more) > len(cand):
            more = np.asarray(more)
            best = min(best, np.linalg.norm(closest_point(tri[more], np.repeat(p[None], len(more), 0)) - p,
                                            axis=1).min())
        out[i] = best
    return None, out, None


# ---------------------------------------------------------------------------------------------------- bake


def bake_displacement(high: TriangleMesh, base: TriangleMesh, texture: int | tuple[int, int] = 512,
                      max_distance: float | None = None, progress: Callable[[str], object] | None = None,
                      high_source: object = "high", base_source: object = "base") -> DisplacementMap:
    """Bake ``high`` onto ``base`` into a ``texture``-sided map (a base without UVs is atlased here), or one of
    ``texture`` = (height, width) texels over the base's own atlas (to share a dynamic texture's size)."""
    high = high.validated(high_source)
    base = base.validated(base_source)
    bad = nonmanifold_edges(base.faces)
    if bad:
        raise InputError(base_source, "faces", f"the base mesh is not manifold: {bad} edges are shared by more "
                         "than two triangles (its displacement volumes would overlap); a manifold decimation "
                         "of the high mesh (strata displace --faces F) avoids this")
    lo, hi = high.bounds()
    diagonal = float(np.linalg.norm(hi.astype(np.float64) - lo))
    started = time.perf_counter()
    distance = float(surface_distance(base.positions, high).max())
    if distance > FAR_LIMIT * diagonal:
        raise InputError(base_source, "positions", f"the base is {distance:.4g} from {high_source} at its farthest "
                         f"vertex, more than {100 * FAR_LIMIT:.0f} % of the high mesh's diagonal ({diagonal:.4g}): "
                         "they are not two versions of one object in one frame")
    if progress:
        progress(f"distance base → high {distance:.4g}")
    if base.uvs is None:
        # xatlas packs charts of small-unit meshes (a 0.15 m bunny) into far fewer texels than asked (212² of
        # 512²), so it parametrizes a copy scaled by a power of two (exact) to a diagonal of about 100 units
        power = 2.0 ** round(math.log2(100.0 / max(float(np.linalg.norm(np.ptp(base.positions, axis=0))), 1e-30)))
        try:
            atlas = build_atlas(TriangleMesh(base.positions * np.float32(power), base.faces), int(np.max(texture)))
        except InputError as exc:
            raise InputError(base_source, "uvs", f"the base has no texture coordinates and cannot be atlased "
                             f"({exc.message})") from None
        base = TriangleMesh(atlas.mesh.positions / np.float32(power), atlas.mesh.faces, atlas.mesh.uvs)
        atlas = replace(atlas, texels_per_unit=atlas.texels_per_unit * power)  # per unit of the unscaled mesh
        size = atlas.size
        if progress:
            progress(f"atlas: {atlas.summary()}")
    else:
        if base.uvs.min() < 0 or base.uvs.max() > 1:
            raise InputError(base_source, "uvs", "texture coordinates outside [0, 1]: not an atlas")
        size = (texture, texture) if np.ndim(texture) == 0 else (int(texture[0]), int(texture[1]))
    # welded: an atlas splits each seam vertex once per chart, and normals averaged per copy would differ across
    # the seam (by up to 1.8 in length on a 1000-face bunny base), so the displaced surface would crack open there
    base = TriangleMesh(base.positions, base.faces, base.uvs, welded_vertex_normals(base.positions, base.faces))
    reach = max_distance if max_distance is not None else max(DEFAULT_REACH * diagonal, 1.5 * distance)
    if not reach > 0:
        raise InputError("--max-distance", "max_distance", f"must be positive, got {reach}")

    surface = surface_map(base, size)
    if len(surface.texel) == 0:
        raise InputError(base_source, "uvs", f"no texel centre of the {size[1]}×{size[0]} texture falls inside a "
                         "triangle; use a larger texture")
    corners = base.faces[surface.face]
    directions = np.einsum("ni,nij->nj", surface.bary, base.normals.astype(np.float64)[corners])
    grid = TriangleGrid.build(high)
    t, face, uv = grid.cast(surface.points, directions, reach)
    hit = face >= 0
    # a line that crosses the surface far beyond the nearest surface point has missed the sheet the base point
    # stands for (it slips past a fold and meets another part): such hits become spikes when drawn, so they are
    # treated as holes (a noisy carved surface gave 1 % of them on a 400-face base)
    near, _ = cKDTree(high.positions).query(surface.points)
    corners = high.positions.astype(np.float64)[high.faces]
    edge = float(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).mean())
    hit &= np.abs(t) * np.linalg.norm(directions, axis=1) <= SLIP * near + 2 * edge
    if not hit.any():
        raise InputError(high_source, "faces", f"no ray from the base within {reach:.4g} meets the high mesh")
    hv = high.vertex_normals().astype(np.float64)
    fh = high.faces[face[hit]]
    b = np.column_stack([1 - uv[hit].sum(axis=1), uv[hit]])
    n_hit = np.einsum("ni,nij->nj", b, hv[fh])
    n_hit /= np.maximum(np.linalg.norm(n_hit, axis=1, keepdims=True), 1e-30)
    d = np.where(hit, t, 0.0)
    normal = np.zeros((len(t), 3))
    normal[hit] = n_hit
    if not hit.all():  # holes in the scan: the nearest hit texel in 3D lends its displacement and normal
        _, nearest = cKDTree(surface.points[hit]).query(surface.points[~hit])
        src = np.flatnonzero(hit)[nearest]
        d[~hit], normal[~hit] = d[src], normal[src]
    h, w = size
    height = np.zeros(h * w, np.float32)
    height[surface.texel] = d
    normals = np.zeros((h * w, 3), np.float32)
    normals[surface.texel] = normal
    height = fill_gutters(height.reshape(h, w), surface.valid)
    normals = fill_gutters(normals.reshape(h, w, 3), surface.valid)
    face_range = face_ranges(base, height)
    return DisplacementMap(base, height.astype(np.float32), normals.astype(np.float32), face_range,
                           float(hit.mean()), time.perf_counter() - started, distance)


def displaced_surface(dmap: DisplacementMap) -> SurfaceMap:
    """The texel → surface map of the displaced surface over the base's atlas: X = P + d N at each texel centre,
    with the scan's normals (the normal map) in place of face normals."""
    surface = surface_map(dmap.base, dmap.size)
    d = dmap.height.reshape(-1)[surface.texel].astype(np.float64)
    normals = dmap.normals.reshape(-1, 3)[surface.texel].astype(np.float64)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return replace(surface, points=dmap.surface_at(surface.face, surface.bary, d), face_normals=normals)


@njit(cache=True)
def _segment_distance2(px, py, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 <= 0 else min(max(((px - ax) * dx + (py - ay) * dy) / length2, 0.0), 1.0)
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return ex * ex + ey * ey


@njit(cache=True, parallel=True)
def _face_range_kernel(corners, height, reach):
    """Per triangle (texel coordinates, texel centres at integers) the min and max of the height over the
    texels within ``reach`` of it."""
    h, w = height.shape
    nf = corners.shape[0]
    out = np.empty((nf, 2), np.float32)
    for f in prange(nf):
        x0, y0 = corners[f, 0, 0], corners[f, 0, 1]
        x1, y1 = corners[f, 1, 0], corners[f, 1, 1]
        x2, y2 = corners[f, 2, 0], corners[f, 2, 1]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        lo = np.inf
        hi = -np.inf
        i_lo = max(math.floor(min(x0, min(x1, x2)) - reach), 0)
        i_hi = min(math.floor(max(x0, max(x1, x2)) + reach) + 1, w - 1)
        j_lo = max(math.floor(min(y0, min(y1, y2)) - reach), 0)
        j_hi = min(math.floor(max(y0, max(y1, y2)) + reach) + 1, h - 1)
        for j in range(j_lo, j_hi + 1):
            for i in range(i_lo, i_hi + 1):
                e0 = (x1 - x0) * (j - y0) - (y1 - y0) * (i - x0)
                e1 = (x2 - x1) * (j - y1) - (y2 - y1) * (i - x1)
                e2 = (x0 - x2) * (j - y2) - (y0 - y2) * (i - x2)
                inside = (e0 >= 0 and e1 >= 0 and e2 >= 0) if area >= 0 else (e0 <= 0 and e1 <= 0 and e2 <= 0)
                if not inside:
                    d2 = min(_segment_distance2(i, j, x0, y0, x1, y1),
                             min(_segment_distance2(i, j, x1, y1, x2, y2), _segment_distance2(i, j, x2, y2, x0, y0)))
                    if d2 > reach * reach:
                        continue
                v = height[j, i]
                lo = min(lo, v)
                hi = max(hi, v)
        if lo > hi:  # a triangle off the texture: the nearest texel to its first corner
            v = height[min(max(round(y0), 0), h - 1), min(max(round(x0), 0), w - 1)]
            lo = v
            hi = v
        out[f, 0] = lo
        out[f, 1] = hi
    return out


def face_ranges(base: TriangleMesh, height: np.ndarray) -> np.ndarray:
    """Per base triangle (min, max) of d over every texel the bilinear surface above it blends: the texels
    within √2 texels of the triangle in texture space (its texels and a one-texel rim). Bilinear values are
    convex blends of four texels, so the range bounds the sampled surface, as §5.4.2's tight volumes need."""
    h, w = height.shape
    corners = base.uvs.astype(np.float64)[base.faces] * np.array([w, h]) - 0.5
    return _face_range_kernel(np.ascontiguousarray(corners), height.astype(np.float32), math.sqrt(2.0) + 1e-6)


# ---------------------------------------------------------------------------------------------------- tangent space


def vertex_tangents(mesh: TriangleMesh) -> np.ndarray:
    """glTF ``TANGENT`` (n, 4): per vertex the unit tangent T along +u, orthogonal to the normal, and the sign w
    with which the bitangent B = w (N × T) points up the image (−v, glTF's v grows downward).

    Per triangle, T ∝ ∂P/∂u and B ∝ −∂P/∂v solve [p₁ − p₀, p₂ − p₀] = [∂P/∂u, ∂P/∂v] [Δuv₁, Δuv₂]; they are
    summed over a vertex's triangles (area-weighted by the unnormalized solution) and Gram–Schmidt'ed."""
    p = mesh.positions.astype(np.float64)
    uv = mesh.uvs.astype(np.float64)
    f = mesh.faces
    e1, e2 = p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    # ∂P/∂u = (e₁ Δv₂ − e₂ Δv₁)/det, ∂P/∂v = (e₂ Δu₁ − e₁ Δu₂)/det, weighted by the 3D area
    weight = (np.linalg.norm(np.cross(e1, e2), axis=1) / np.where(np.abs(det) > 1e-30, det, np.inf))[:, None]
    du = (e1 * d2[:, 1:] - e2 * d1[:, 1:]) * weight
    dv = (e2 * d1[:, :1] - e1 * d2[:, :1]) * weight
    t = np.zeros_like(p)
    b = np.zeros_like(p)
    for i in range(3):
        np.add.at(t, f[:, i], du)
        np.add.at(b, f[:, i], -dv)
    n = mesh.vertex_normals().astype(np.float64)
    t -= n * np.einsum("ij,ij->i", t, n)[:, None]
    length = np.linalg.norm(t, axis=1, keepdims=True)
    fallback = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t = np.where(length > 1e-12, t / np.maximum(length, 1e-30), fallback / np.linalg.norm(fallback, axis=1,
                                                                                           keepdims=True))
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), b) < 0, -1.0, 1.0)
    return np.column_stack([t, w]).astype(np.float32)


def tangent_space_normals(dmap: DisplacementMap) -> np.ndarray:
    """The normal map in each texel's tangent frame (T, B, N interpolated over the base, as glTF viewers
    rebuild it): (n·T, n·B, n·N) normalized, H×W×3; gutters filled."""
    surface = surface_map(dmap.base, dmap.size)
    tan = vertex_tangents(dmap.base).astype(np.float64)
    corners = dmap.base.faces[surface.face]
    n = np.einsum("ni,nij->nj", surface.bary, dmap.base.normals.astype(np.float64)[corners])
    t = np.einsum("ni,nij->nj", surface.bary, tan[corners, :3])
    w = np.einsum("ni,ni->n", surface.bary, tan[corners, 3])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    t -= n * np.einsum("ij,ij->i", t, n)[:, None]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-30)
    b = np.cross(n, t) * np.where(w < 0, -1.0, 1.0)[:, None]
    m = dmap.normals.reshape(-1, 3)[surface.texel].astype(np.float64)
    local = np.column_stack([np.einsum("ij,ij->i", m, t), np.einsum("ij,ij->i", m, b), np.einsum("ij,ij->i", m, n)])
    local /= np.maximum(np.linalg.norm(local, axis=1, keepdims=True), 1e-30)
    h, w_ = dmap.size
    out = np.zeros((h * w_, 3), np.float32)
    out[:, 2] = 1.0
    out[surface.texel] = local
    return fill_gutters(out.reshape(h, w_, 3), surface.valid)
