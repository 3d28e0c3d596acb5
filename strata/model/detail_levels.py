"""Discrete levels of detail of a textured mesh, for drawing it small (thesis §6.1.2's scenes of many objects).

A model that covers a few hundred pixels does not need its full mesh: its triangles shrink below a pixel, and a
rasterizer then pays per triangle (vertex work, set-up, and shading whole pixel blocks for each sliver) rather
than per pixel. The thesis leaves shape below the base mesh to fragments (§5.3: the displacement map's
pixel-driven level of detail); this is the base mesh's own: a chain of coarser meshes over the same texture
atlas, and a renderer that draws each object with the coarsest level whose error it cannot see (Luebke et al.
2003, "Level of Detail for 3D Graphics", ch. 2 and 4: discrete LOD chosen by screen-space error).

**Levels.** Level ℓ decimates the full mesh to about n / stepˡ faces by quadric edge collapse
(:func:`strata.model.simplify.decimate_piece`) with every border vertex locked. A textured mesh's charts are
separate pieces (each seam vertex is duplicated, one copy per chart), so the locked borders are the chart
outlines: both copies of a seam vertex stay where they are, no crack opens between charts, and every triangle
stays inside one chart of the atlas. A vertex that the collapses moved takes the texture coordinate and normal
of its closest point on the full mesh's triangles of its own chart (barycentric interpolation there). The chain
stops when a level would keep more than 1 / ``MIN_GAIN`` of the previous level's faces (locked outlines leave
little to collapse), fall under ``min_faces``, or be off by more than ``MAX_ERROR`` of the mesh's bounding-box
diagonal (collapses forced past what the locked outlines allow fold the surface; such a level is no
approximation of the shape).

**Error.** ε_ℓ is the largest distance from level ℓ to the full mesh found at its vertices and at each of its
triangles' centroids and edge midpoints (the deviation of a flat coarse triangle peaks inside it). Distances
are to the nearest of the ``CANDIDATES`` triangles whose centroids are closest, so ε is never below the true
distance at those points. Drawn at depth z with focal length f and scale s, a level is off by at most
f · s · ε_ℓ / z pixels (:func:`projected_error`), and a renderer picks the coarsest level under its tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from trimesh.triangles import closest_point, points_to_barycentric

from strata.core.components import vertex_roots
from strata.core.mesh import TriangleMesh
from strata.model.simplify import decimate_piece

STEP = 4          # each level has about 1/STEP of the full mesh's faces of the level before
MIN_FACES = 32    # no level below this
MIN_GAIN = 1.5    # a level must cut the previous level's faces by at least this factor
MAX_ERROR = 0.05  # of the bounding-box diagonal: the coarsest error a level may have
CANDIDATES = 16   # triangles searched per closest point (by centroid distance)


@dataclass(frozen=True, eq=False)
class DetailLevel:
    """One level: its ``mesh`` (the full mesh's texture atlas) and ``error``, its largest distance from the full
    mesh in model units (0 for the full mesh itself)."""

    mesh: TriangleMesh
    error: float


def detail_levels(mesh: TriangleMesh, step: int = STEP, min_faces: int = MIN_FACES) -> tuple[DetailLevel, ...]:
    """The full ``mesh`` (error 0) and its coarser levels, coarsest last (module docstring)."""
    mesh = mesh.validated()
    if step < 2:
        raise ValueError("step must be at least 2")
    chart = vertex_roots(mesh.faces, len(mesh.positions))
    face_chart = chart[mesh.faces[:, 0]]
    triangles = mesh.positions.astype(np.float64)[mesh.faces]
    tree = cKDTree(triangles.mean(axis=1))
    lo, hi = mesh.bounds()
    worst = MAX_ERROR * float(np.linalg.norm(hi - lo))
    levels = [DetailLevel(mesh, 0.0)]
    target = len(mesh.faces) // step
    while target >= min_faces:
        v, f, origin = decimate_piece(mesh.positions, mesh.faces, target, max_loop=0)
        if len(f) * MIN_GAIN > len(levels[-1].mesh.faces):
            break
        coarse = _carry_attributes(mesh, triangles, tree, chart, face_chart, v, f.astype(np.int32), origin)
        level = DetailLevel(coarse, _error(coarse, triangles, tree))
        if level.error > worst:
            break
        levels.append(level)
        target //= step
    return tuple(levels)


def projected_error(error: float | np.ndarray, focal: float, scale: float | np.ndarray,
                    depth: float | np.ndarray) -> float | np.ndarray:
    """Pixels a level of ``error`` (model units) may be off by, drawn at scale ``scale`` and camera depth
    ``depth`` > 0 with focal length ``focal`` (pixels); numbers or arrays that broadcast."""
    return focal * scale * error / depth


def _nearest(triangles: np.ndarray, tree: cKDTree, points: np.ndarray, allowed: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each point, the nearest of its candidate triangles (those with the closest centroids; with
    ``allowed`` (points, candidates) → bool, only the allowed ones): (distance, face, closest point); face −1
    and distance +∞ where no candidate is allowed."""
    k = min(CANDIDATES, len(triangles))
    _, cand = tree.query(points, k=k)
    cand = cand.reshape(len(points), k)
    near = closest_point(triangles[cand.ravel()], np.repeat(points, k, axis=0)).reshape(len(points), k, 3)
    dist = np.linalg.norm(near - points[:, None], axis=2)
    if allowed is not None:
        dist = np.where(allowed(cand), dist, np.inf)
    best = dist.argmin(axis=1)
    rows = np.arange(len(points))
    face = np.where(np.isfinite(dist[rows, best]), cand[rows, best], -1)
    return dist[rows, best], face, near[rows, best]


def _carry_attributes(mesh: TriangleMesh, triangles: np.ndarray, tree: cKDTree, chart: np.ndarray,
                      face_chart: np.ndarray, v: np.ndarray, f: np.ndarray, origin: np.ndarray) -> TriangleMesh:
    """The decimated mesh with each vertex's uv and normal: its own where it did not move, else those of its
    closest point on the full mesh within its chart."""
    uvs = None if mesh.uvs is None else mesh.uvs[origin].astype(np.float64)
    normals = None if mesh.normals is None else mesh.normals[origin].astype(np.float64)
    moved = np.flatnonzero(np.any(v != mesh.positions[origin], axis=1))
    if len(moved) and (uvs is not None or normals is not None):
        own = chart[origin[moved]]
        _, face, near = _nearest(triangles, tree, v[moved].astype(np.float64),
                                 lambda cand: face_chart[cand] == own[:, None])
        found = face >= 0  # else (no candidate in its chart) the vertex keeps its own attributes
        idx, face = moved[found], face[found]
        bary = points_to_barycentric(triangles[face], near[found])
        corners = mesh.faces[face]
        if uvs is not None:
            uvs[idx] = np.einsum("nj,njc->nc", bary, mesh.uvs[corners].astype(np.float64))
        if normals is not None:
            n = np.einsum("nj,njc->nc", bary, mesh.normals[corners].astype(np.float64))
            normals[idx] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return TriangleMesh(v.astype(np.float32), f, None if uvs is None else uvs.astype(np.float32),
                        None if normals is None else normals.astype(np.float32))


def _error(coarse: TriangleMesh, triangles: np.ndarray, tree: cKDTree) -> float:
    """Module docstring's ε: the largest distance to the full mesh at the coarse vertices, centroids and edge
    midpoints."""
    p = coarse.positions.astype(np.float64)
    corners = p[coarse.faces]
    samples = np.concatenate([p, corners.mean(axis=1), (corners + np.roll(corners, 1, axis=1)).reshape(-1, 3) / 2])
    distance, _, _ = _nearest(triangles, tree, samples)
    return float(distance.max())
