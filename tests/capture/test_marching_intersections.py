"""Marching intersections against the dense voxel definition of the visual hull, on an analytic sphere."""

from __future__ import annotations

import numpy as np

from strata.capture.marching_intersections import Grid, carve, other_axes
from strata.capture.voxel_carving import carve_voxels
from strata.core.camera import intrinsics, look_at


def family_occupancy(hull, grid):
    """Dense occupancy per family (test only): whether each grid sample lies in one of its ray's intervals."""
    n = grid.n
    occ = np.zeros((3, n, n, n), dtype=bool)
    for a, fam in enumerate(hull.families):
        b, c = other_axes(a)
        s = grid.coords(a)
        for r in range(n * n):
            inside = np.zeros(n, dtype=bool)
            for lo, hi in fam.bounds[fam.offsets[r]:fam.offsets[r + 1]]:
                inside |= (s >= lo) & (s < hi)
            idx = [slice(None)] * 3
            idx[b], idx[c] = r // n, r % n
            occ[a][tuple(idx)] = inside
    return occ


def test_exact_mode_equals_voxel_carving_at_every_sample(sphere_views):
    cams, masks = sphere_views
    grid = Grid(np.full(3, -1.2), np.full(3, 1.2), 48)
    hull = carve(grid, cams, masks, line_tolerance=0.0)
    voxel = carve_voxels(grid, cams, masks)
    occ = family_occupancy(hull, grid)
    for a in range(3):
        assert np.array_equal(occ[a], voxel), f"family {a} differs from voxel carving"
    assert voxel.sum() > 0.3 * voxel.size * np.pi / 6


def test_line_cache_walks_fewer_lines_and_stays_close(sphere_views):
    cams, masks = sphere_views
    grid = Grid(np.full(3, -1.2), np.full(3, 1.2), 96)
    exact = carve(grid, cams, masks, line_tolerance=0.0)
    cached = carve(grid, cams, masks, line_tolerance=0.05)
    assert cached.lines_walked < 0.7 * exact.lines_walked
    assert abs(cached.rays_carved - exact.rays_carved) <= 1e-3 * exact.rays_carved
    voxel = carve_voxels(grid, cams, masks)
    disagree = (family_occupancy(cached, grid) != voxel[None]).sum()
    assert disagree < 1e-3 * voxel.sum()


def test_memory_is_quadratic_not_cubic(sphere_views):
    cams, masks = sphere_views
    grid = Grid(np.full(3, -1.2), np.full(3, 1.2), 128)
    hull = carve(grid, cams, masks)
    # A sphere: about two crossings per ray that hits it, stored as one interval (16 bytes) per ray.
    assert hull.nbytes < 3 * 128 * 128 * (8 + 16 * 2)
    assert hull.nbytes < 128**3 / 2  # below even a one-byte-per-voxel N³ array


def test_views_that_miss_the_box_constrain_nothing(sphere_views):
    cams, masks = sphere_views
    grid = Grid(np.full(3, -1.2), np.full(3, 1.2), 32)
    away = look_at([10, 0, 0], [20, 0, 0], [0, 0, 1], intrinsics(300, 320, 240), 320, 240)
    with_away = carve(grid, [*cams, away], [*masks, np.zeros((240, 320), dtype=bool)])
    without = carve(grid, cams, masks)
    for f, g in zip(with_away.families, without.families, strict=True):
        assert np.array_equal(f.offsets, g.offsets) and np.allclose(f.bounds, g.bounds)
