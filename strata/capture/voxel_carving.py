"""Dense voxel carving, the baseline visual hull (thesis §3.2.2, "volumetric methods").

Every sample X of an N×N×N grid is projected into every view, one view after another (the textbook loop,
no skipping of samples already carved); it is carved when some view sees it, in its frustum, on a
background pixel (pixel = round(u), the pixel whose square contains u). The surviving
occupancy is meshed with scikit-image's marching cubes at level ½, so vertices sit at edge midpoints: the
aliasing that marching intersections removes by keeping exact crossings. Memory is O(N³).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from skimage.measure import marching_cubes

from strata.capture.marching_intersections import Grid
from strata.core.camera import Camera


@njit(cache=True, parallel=True)
def _carve_view(lo, h, n, P, mask, occ):
    height, width = mask.shape
    for i in prange(n):
        x = lo[0] + i * h[0]
        for j in range(n):
            y = lo[1] + j * h[1]
            for k in range(n):
                z = lo[2] + k * h[2]
                hz = P[2, 0] * x + P[2, 1] * y + P[2, 2] * z + P[2, 3]
                if hz <= 0.0:
                    continue
                pu = math.floor((P[0, 0] * x + P[0, 1] * y + P[0, 2] * z + P[0, 3]) / hz + 0.5)
                pv = math.floor((P[1, 0] * x + P[1, 1] * y + P[1, 2] * z + P[1, 3]) / hz + 0.5)
                if 0 <= pu < width and 0 <= pv < height and not mask[pv, pu]:
                    occ[i, j, k] = False


def carve_voxels(grid: Grid, cameras: list[Camera], masks: list[np.ndarray], progress=None) -> np.ndarray:
    """Occupancy (N, N, N) bool of the grid samples inside every silhouette cone, one view at a time."""
    occ = np.ones((grid.n,) * 3, dtype=np.bool_)
    lo, h = grid.lo.astype(np.float64), grid.spacing.astype(np.float64)
    for cam, mask in zip(cameras, masks, strict=True):
        _carve_view(lo, h, grid.n, cam.P, np.ascontiguousarray(mask, dtype=np.bool_), occ)
        if progress is not None:
            progress()
    return occ


def voxel_surface(grid: Grid, occupancy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes (scikit-image) of the occupancy, padded with empty samples so the mesh is closed."""
    padded = np.pad(occupancy, 1).astype(np.float32)
    verts, faces, _, _ = marching_cubes(padded, level=0.5, spacing=tuple(grid.spacing))
    verts = verts + (grid.lo - grid.spacing)
    # scikit-image orients faces toward increasing values (inside); Strata's meshes face outward.
    return verts.astype(np.float64), faces[:, ::-1].astype(np.int64)
