"""A synthetic capture of any shape given as a signed distance field, wearing a procedural texture (for tests
and benchmarks of multi-view stereo, where the true surface must be known exactly).

The field is meshed by marching cubes on an n³ grid over its box; each view is the mesh's z-buffer
(:mod:`strata.core.rasterize`): the point seen at each pixel, coloured by a 3-D value noise (random values on a
lattice of spacing ``feature``, trilinearly interpolated: blotches of every grey, so windows everywhere have
texture and no two look alike) times a Lambert term under a fixed light. The masks are the exact coverage.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import ndimage
from skimage.measure import marching_cubes

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize


def sdf_mesh(sdf: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, n: int = 128) -> TriangleMesh:
    """The zero level set of ``sdf`` (points (m, 3) → values, negative inside) over the box [lo, hi], outward."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    axes = [np.linspace(lo[a], hi[a], n) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = sdf(grid).reshape(n, n, n).astype(np.float32)
    spacing = tuple((hi - lo) / (n - 1))
    verts, faces, _, _ = marching_cubes(values, level=0.0, spacing=spacing)
    # The field is negative inside, so scikit-image's faces already point toward increasing values: outward.
    return TriangleMesh(verts + lo, faces.astype(np.int64))


def ring_cameras(views: int, size: tuple[int, int], elevations: tuple[float, ...] = (30.0, 60.0),
                 distance: float = 3.0, focal: float = 1.3) -> list[Camera]:
    """Views alternating between rings at ``elevations`` (degrees), looking at the origin, z up."""
    width, height = size
    K = intrinsics(focal * width, width, height)
    cameras = []
    for k in range(views):
        e = math.radians(elevations[k % len(elevations)])
        a = 2 * math.pi * k / views
        eye = distance * np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])
        cameras.append(look_at(eye, np.zeros(3), np.array([0.0, 0.0, 1.0]), K, width, height, f"view_{k:03d}.png"))
    return cameras


def textured_views(mesh: TriangleMesh, cameras: list[Camera], feature: float = 0.04, seed: int = 0,
                   light: tuple[float, float, float] = (0.3, -0.4, 0.85)) -> list[np.ndarray]:
    """RGBA uint8 views of ``mesh`` wearing value noise of lattice spacing ``feature`` (alpha: the coverage)."""
    lo, hi = mesh.bounds()
    lattice_lo = lo - 2 * feature
    cells = np.ceil((hi - lattice_lo) / feature).astype(int) + 3
    lattice = np.random.default_rng(seed).random(tuple(cells))
    to_light = np.asarray(light, dtype=np.float64)
    to_light /= np.linalg.norm(to_light)
    p = mesh.positions
    f = mesh.faces
    normals = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    out = []
    for cam in cameras:
        raster = rasterize(p, f, cam)
        v, u = np.nonzero(raster.mask)
        rays = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64) @ np.linalg.inv(cam.K).T
        X = (rays * raster.depth[v, u, None].astype(np.float64) - cam.t) @ cam.R
        noise = ndimage.map_coordinates(lattice, ((X - lattice_lo) / feature).T, order=1, mode="nearest")
        shade = 0.3 + 0.7 * np.clip(normals[raster.face[v, u]] @ to_light, 0.0, None)
        linear = (0.05 + 0.9 * noise)[:, None] * np.array([0.9, 0.75, 0.6]) * shade[:, None]
        rgba = np.zeros((cam.height, cam.width, 4), dtype=np.uint8)
        rgba[v, u, :3] = linear_to_srgb8(linear)
        rgba[v, u, 3] = 255
        out.append(rgba)
    return out


def dented_box_sdf(points: np.ndarray, half: tuple[float, float, float] = (0.5, 0.5, 0.3),
                   bowl_radius: float = 0.35, bowl_height: float = 0.15) -> np.ndarray:
    """A box with a spherical bowl pressed into its top face: a concavity no silhouette reveals (every
    silhouette of it is the box's), depth ``bowl_radius − bowl_height`` at its centre."""
    q = np.abs(points) - np.asarray(half)
    box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    centre = np.array([0.0, 0.0, half[2] + bowl_height])
    bowl = np.linalg.norm(points - centre, axis=1) - bowl_radius
    return np.maximum(box, -bowl)
