"""Geometry from photo-consistency, bounded by the visual hull (thesis §7.1.1: shape from the images' parallax,
given an approximate geometry).

A visual hull contains the object and touches it only along the silhouettes' rims; in concavities and between
rims it lies outside. So the surface is searched for *inside* the hull, along each vertex's inward normal:
X(s) = p − s n, s ∈ [0, S] (S = :attr:`RefineConfig.depth` × the bounding-box diagonal, K = ``steps``
candidates).

**Photo-consistency.** A vertex is scored in the views that see it on the hull (in front of the depth buffer
within τ, facing the camera by more than ``min_cos``), at most ``views`` of them, the most frontal first. At
each candidate a P × P patch on the tangent plane (spacing h: one pixel of the most frontal view at that
depth, × ``patch_scale``) is projected into every chosen view and sampled bilinearly in grey (sRGB luma);
each view's patch is made zero-mean and unit-length, and the score is their mean pairwise normalized cross
correlation, ( |Σ_j q̂_j|² − J ) / (J (J − 1)), in [−1, 1]. NCC ignores each view's gain and offset, so
exposure and shading differences between views do not move the surface. A vertex's offset is the best
candidate's (refined by a parabola through its neighbours); its confidence c = max(0, NCC)², and 0 when
fewer than two views see it, the patch is flat in every view (no texture: NCC says nothing), or the best
score does not stand out of the curve (best − median < ``min_peak``).

**Regularization.** Offsets are noisy and textureless regions have none, so the field s is smoothed over the
mesh: minimize Σ_v c_v (s_v − ŝ_v)² + λ Σ_edges (s_u − s_v)² + ε Σ_v s_v², a sparse symmetric positive
definite system (the ε term pulls vertices with no data, and no neighbours with data, back to the hull).
The result is clipped to [0, S] and the vertices moved. ``rounds`` repeats with the moved mesh's normals and
visibility, searching around the current surface.

**What the silhouettes still say** (when the masks are given). The hull's rim vertices, those within a pixel
or two of a silhouette's edge in a view they are tangent to, lie on the object: they are pinned (offset 0 at
weight :data:`PIN`), so the refined model keeps the silhouettes. And no vertex goes deeper than the middle of
the hull: the hull's interior (grid points inside every mask they project into) has a distance transform D;
along X(s), s stops where D stops growing (the medial surface), so thin parts (lego's arm, the dino's tail)
are not pushed through themselves.

Numba kernels on the CPU; no GPU needed.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy import ndimage, sparse
from scipy.sparse.linalg import spsolve

from strata.core.camera import Camera
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize
from strata.model.plane_sweep import bilinear_inside

PIN = 1.0


@dataclass(frozen=True)
class RefineConfig:
    """Search depth (fraction of the bounding-box diagonal), candidates, views per vertex, patch size and scale,
    least frontal view, depth tolerance (fraction of the diagonal), smoothness λ, pull to the hull ε, rounds,
    least peak above the median NCC; with masks: the interior grid's cells along the longest side, and what
    makes a rim vertex (within ``rim_pixels`` of a silhouette's edge in a view it is tangent to, |cos| <
    ``rim_cos``)."""

    depth: float = 0.06
    steps: int = 48
    views: int = 6
    patch: int = 7
    patch_scale: float = 1.5
    min_cos: float = 0.3
    depth_tolerance: float = 0.005
    smoothness: float = 16.0
    pull: float = 0.05
    rounds: int = 2
    min_peak: float = 0.15
    grid: int = 96
    rim_pixels: float = 1.0
    rim_cos: float = 0.1


@dataclass(frozen=True, eq=False)
class Refinement:
    """The refined ``mesh``, per vertex the total ``offset`` (≥ 0, along the inward normal of each round) and
    the last round's ``confidence``; ``scored`` the fraction of vertices with any photo-consistency data."""

    mesh: TriangleMesh
    offset: np.ndarray
    confidence: np.ndarray
    scored: float


def _vertex_normals(mesh: TriangleMesh) -> np.ndarray:
    p = mesh.positions.astype(np.float64)
    f = mesh.faces
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _visible_views(mesh: TriangleMesh, normals: np.ndarray, cameras: Sequence[Camera], config: RefineConfig
                   ) -> np.ndarray:
    """Per vertex the views (n, J) int32 that see it, −1 padded, most frontal first."""
    p = mesh.positions.astype(np.float64)
    lo, hi = mesh.bounds()
    tol = config.depth_tolerance * float(np.linalg.norm(hi - lo))
    cosines = np.full((len(p), len(cameras)), -1.0)
    for j, camera in enumerate(cameras):
        depth = rasterize(p, mesh.faces, camera).depth
        uv, z = camera.project(p)
        to_cam = camera.centre - p
        cos = np.einsum("ij,ij->i", normals, to_cam) / np.linalg.norm(to_cam, axis=1)
        u, v = uv[:, 0], uv[:, 1]
        inside = (z > 0) & np.isfinite(u) & np.isfinite(v) & (u >= 0) & (v >= 0) & (u <= camera.width - 1) & \
            (v <= camera.height - 1)
        iu = np.clip(np.rint(np.nan_to_num(u)), 0, camera.width - 1).astype(np.int64)
        iv = np.clip(np.rint(np.nan_to_num(v)), 0, camera.height - 1).astype(np.int64)
        seen = inside & (cos > config.min_cos) & (z <= depth[iv, iu] + tol)
        cosines[seen, j] = cos[seen]
    order = np.argsort(-cosines, axis=1)[:, :config.views]
    best = np.take_along_axis(cosines, order, axis=1)
    return np.where(best > config.min_cos, order, -1).astype(np.int32)


@njit(cache=True, parallel=True)
def _scores(points, normals, tangent1, tangent2, spacing, views, images, P, t, offsets, patch):
    """NCC (n, K) of each vertex at each offset along its inward normal; NaN where it cannot be scored."""
    n = points.shape[0]
    K = offsets.shape[0]
    J = views.shape[1]
    half = (patch - 1) / 2.0
    out = np.full((n, K), np.nan)
    for v in prange(n):
        count = 0
        for j in range(J):
            if views[v, j] >= 0:
                count += 1
        if count < 2:
            continue
        q = np.empty((count, patch * patch))
        for k in range(K):
            ok = True
            for jj in range(count):
                cam = views[v, jj]
                for a in range(patch):
                    for b in range(patch):
                        da, db = spacing[v] * (a - half), spacing[v] * (b - half)
                        x0 = points[v, 0] - offsets[k] * normals[v, 0] + da * tangent1[v, 0] + db * tangent2[v, 0]
                        x1 = points[v, 1] - offsets[k] * normals[v, 1] + da * tangent1[v, 1] + db * tangent2[v, 1]
                        x2 = points[v, 2] - offsets[k] * normals[v, 2] + da * tangent1[v, 2] + db * tangent2[v, 2]
                        xc0 = P[cam, 0, 0] * x0 + P[cam, 0, 1] * x1 + P[cam, 0, 2] * x2 + t[cam, 0]
                        xc1 = P[cam, 1, 0] * x0 + P[cam, 1, 1] * x1 + P[cam, 1, 2] * x2 + t[cam, 1]
                        xc2 = P[cam, 2, 0] * x0 + P[cam, 2, 1] * x1 + P[cam, 2, 2] * x2 + t[cam, 2]
                        if xc2 <= 0:
                            ok = False
                            break
                        val = bilinear_inside(images[cam], xc0 / xc2, xc1 / xc2)
                        if np.isnan(val):
                            ok = False
                            break
                        q[jj, a * patch + b] = val
                    if not ok:
                        break
                if not ok:
                    break
                mean = q[jj].mean()
                norm = 0.0
                for i in range(patch * patch):
                    q[jj, i] -= mean
                    norm += q[jj, i] * q[jj, i]
                if norm < 1e-8 * patch * patch:  # a flat patch: no texture to correlate
                    ok = False
                    break
                norm = np.sqrt(norm)
                for i in range(patch * patch):
                    q[jj, i] /= norm
            if not ok:
                continue
            total = 0.0
            for i in range(patch * patch):
                s = 0.0
                for jj in range(count):
                    s += q[jj, i]
                total += s * s
            out[v, k] = (total - count) / (count * (count - 1))
    return out


def _tangents(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(normals[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(normals, t1)


def _best_offsets(scores: np.ndarray, offsets: np.ndarray, min_peak: float) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex: the sub-step offset of the NCC peak and its confidence (0 where none stands out)."""
    filled = np.where(np.isfinite(scores), scores, -1.0)
    k = np.argmax(filled, axis=1)
    rows = np.arange(len(scores))
    best = filled[rows, k]
    valid = np.isfinite(scores).sum(axis=1) >= max(3, scores.shape[1] // 2)
    with warnings.catch_warnings():  # a vertex with no finite score has no median: it gets no confidence
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(np.where(np.isfinite(scores), scores, np.nan), axis=1) if scores.size else best
    median = np.where(np.isfinite(median), median, 1.0)
    step = offsets[1] - offsets[0] if len(offsets) > 1 else 0.0
    left = filled[rows, np.maximum(k - 1, 0)]
    right = filled[rows, np.minimum(k + 1, len(offsets) - 1)]
    curve = left - 2 * best + right
    inner = (k > 0) & (k < len(offsets) - 1) & (curve < 0)
    shift = np.where(inner, 0.5 * (left - right) / np.where(inner, curve, 1.0), 0.0)
    found = offsets[k] + np.clip(shift, -0.5, 0.5) * step
    confidence = np.where(valid & (best - median >= min_peak), np.maximum(best, 0.0) ** 2, 0.0)
    return found, confidence


def _smooth(mesh: TriangleMesh, target: np.ndarray, confidence: np.ndarray, config: RefineConfig) -> np.ndarray:
    n = len(mesh.positions)
    f = mesh.faces
    edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    adjacency = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    adjacency = (adjacency + adjacency.T).tocsr()
    laplacian = sparse.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency
    system = sparse.diags(confidence + config.pull) + config.smoothness * laplacian
    return spsolve(system.tocsc(), confidence * target)


def _interior(mesh: TriangleMesh, cameras: Sequence[Camera], masks: Sequence[np.ndarray], cells: int
              ) -> tuple[np.ndarray, float, np.ndarray]:
    """(origin, cell size, D): the distance (world units) of each grid point inside the hull (inside every mask
    it projects into; off the image constrains nothing) to the nearest point outside."""
    lo, hi = mesh.bounds()
    size = float((hi - lo).max()) / cells
    origin = lo - 2 * size
    shape = np.ceil((hi - lo) / size).astype(int) + 5
    axes = [origin[k] + size * np.arange(shape[k]) for k in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.ones(len(points), bool)
    for camera, mask in zip(cameras, masks, strict=True):
        uv, z = camera.project(points[inside])
        u, v = np.rint(np.nan_to_num(uv[:, 0], nan=-1)).astype(np.int64), np.rint(np.nan_to_num(uv[:, 1], nan=-1))
        v = v.astype(np.int64)
        on = (z > 0) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        keep = np.ones(on.shape, bool)
        keep[on] = mask[v[on], u[on]]
        inside[np.flatnonzero(inside)[~keep]] = False
    distance = ndimage.distance_transform_edt(inside.reshape(shape)) * size
    return origin, size, distance


def _reach(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, interior) -> np.ndarray:
    """Per vertex, the largest of ``offsets`` (≥ 0) before the interior distance stops growing along −n."""
    origin, size, distance = interior
    ahead = offsets[offsets >= 0]
    samples = points[:, None, :] - ahead[None, :, None] * normals[:, None, :]
    index = np.clip(np.rint((samples - origin) / size).astype(np.int64), 0, np.array(distance.shape) - 1)
    d = distance[index[..., 0], index[..., 1], index[..., 2]]
    falling = np.diff(d, axis=1) < -0.5 * size  # past the middle (half a cell of slack for the grid)
    first = np.where(falling.any(axis=1), np.argmax(falling, axis=1), len(ahead) - 1)
    return ahead[first]


def _rims(points: np.ndarray, normals: np.ndarray, cameras: Sequence[Camera], masks: Sequence[np.ndarray],
          config: RefineConfig) -> np.ndarray:
    """Vertices on a silhouette's rim generator: near the mask's edge in a view that sees them edge-on."""
    rim = np.zeros(len(points), bool)
    for camera, mask in zip(cameras, masks, strict=True):
        edge = np.where(mask, ndimage.distance_transform_edt(mask), ndimage.distance_transform_edt(~mask))
        uv, z = camera.project(points)
        to_cam = camera.centre - points
        cos = np.abs(np.einsum("ij,ij->i", normals, to_cam)) / np.linalg.norm(to_cam, axis=1)
        u, v = np.nan_to_num(uv[:, 0], nan=-1), np.nan_to_num(uv[:, 1], nan=-1)
        on = (z > 0) & (u >= 0) & (v >= 0) & (u <= camera.width - 1) & (v <= camera.height - 1)
        iu, iv = np.rint(u[on]).astype(np.int64), np.rint(v[on]).astype(np.int64)
        rim[np.flatnonzero(on)] |= (edge[iv, iu] <= config.rim_pixels) & (cos[on] < config.rim_cos)
    return rim


def refine_by_photo_consistency(mesh: TriangleMesh, photos: Callable[[int], np.ndarray], cameras: Sequence[Camera],
                                config: RefineConfig = RefineConfig(), masks: Sequence[np.ndarray] | None = None,
                                progress: Callable[[int], object] | None = None) -> Refinement:
    """Move ``mesh``'s vertices (a closed visual hull, shared vertices) inward to where the photos agree; with
    the silhouettes ``masks``, rim vertices stay and none goes past the middle of the hull."""
    images = np.stack([(photos(i)[..., :3].astype(np.float32) @ np.float32([0.2126, 0.7152, 0.0722])) / 255.0
                       for i in range(len(cameras))]) if len({(c.height, c.width) for c in cameras}) == 1 else None
    if images is None:
        raise ValueError("photo-consistency needs photos of one size")
    P = np.stack([c.K @ c.R for c in cameras]).astype(np.float64)
    t = np.stack([c.K @ c.t for c in cameras]).astype(np.float64)
    lo, hi = mesh.bounds()
    depth = config.depth * float(np.linalg.norm(hi - lo))
    current = mesh.positions.astype(np.float64)
    total = np.zeros(len(current))
    confidence = np.zeros(len(current))
    scored = 0.0
    interior = _interior(mesh, cameras, masks, config.grid) if masks is not None else None
    for r in range(config.rounds):
        moved = TriangleMesh(current.astype(np.float32), mesh.faces)
        normals = _vertex_normals(moved)
        views = _visible_views(moved, normals, cameras, config)
        # the patch spacing: one pixel of the most frontal view, at the vertex's depth in it
        first = np.maximum(views[:, 0], 0)
        z = np.einsum("nij,nj->ni", np.stack([cameras[j].R for j in range(len(cameras))])[first], current)[:, 2] + \
            np.stack([c.t for c in cameras])[first, 2]
        focal = np.array([0.5 * (c.K[0, 0] + c.K[1, 1]) for c in cameras])[first]
        spacing = config.patch_scale * np.maximum(z, 1e-9) / focal
        # the first round searches the whole band inside the hull; later ones around where the surface is now
        if r == 0:
            offsets = np.linspace(0.0, depth, config.steps)
        else:
            reach = 0.25 * depth
            offsets = np.linspace(-reach, reach, max(config.steps // 2, 3))
        t1, t2 = _tangents(normals)
        scores = _scores(current, normals, t1, t2, spacing, views, images, P, t, offsets, config.patch)
        reach = np.full(len(current), np.inf)
        if interior is not None:
            reach = _reach(current, normals, offsets, interior)
            scores[offsets[None, :] > reach[:, None]] = np.nan
        found, confidence = _best_offsets(scores, offsets, config.min_peak)
        if masks is not None:
            rim = _rims(current, normals, cameras, masks, config)
            found[rim], confidence[rim] = 0.0, PIN
        scored = float((confidence > 0).mean())
        step = _smooth(moved, found, confidence, config)
        # never outside the hull, never deeper than the band or past the middle of the hull
        step = np.minimum(np.clip(total + step, 0.0, depth) - total, reach)
        current = current - step[:, None] * normals
        total += step
        if progress is not None:
            progress(1)
    return Refinement(TriangleMesh(current.astype(np.float32), mesh.faces), total, confidence, scored)
