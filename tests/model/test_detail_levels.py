"""Levels of detail of a textured mesh: each coarser, its error an upper bound of its distance from the full mesh,
the atlas's seams kept, and the texture coordinates of moved vertices those of the surface they moved over."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from strata.core.mesh import uv_sphere
from strata.model.detail_levels import MIN_GAIN, detail_levels, projected_error
from strata.model.displacement_bake import surface_distance

SPHERE = uv_sphere(1.0, 64, 128)  # a seam column and a copy of each pole per segment: 258 locked vertices


@pytest.fixture(scope="module")
def levels():
    return detail_levels(SPHERE)


def test_each_level_is_coarser_and_its_error_bounds_its_distance(levels):
    assert len(levels) >= 3 and levels[0].mesh is not SPHERE and levels[0].error == 0.0
    faces = [len(level.mesh.faces) for level in levels]
    assert all(b * MIN_GAIN <= a for a, b in pairwise(faces)), faces
    errors = [level.error for level in levels]
    assert errors == sorted(errors) and errors[-1] <= 0.05 * np.linalg.norm(np.ptp(SPHERE.positions, axis=0))
    for level in levels[1:]:
        p = level.mesh.positions.astype(np.float64)
        corners = p[level.mesh.faces]
        samples = np.concatenate([p, corners.mean(axis=1), (corners + np.roll(corners, 1, axis=1)).reshape(-1, 3) / 2])
        exact = surface_distance(samples, SPHERE).max()
        assert exact <= level.error + 1e-9 <= 1.5 * exact + 1e-9  # an upper bound, and a close one


def test_seams_stay_and_moved_vertices_take_the_uv_of_where_they_are(levels):
    seam = SPHERE.positions[np.isin(np.arange(len(SPHERE.positions)), _border_vertices(SPHERE.faces))]
    for level in levels[1:]:
        mesh = level.mesh
        kept = {tuple(p) for p in mesh.positions[_border_vertices(mesh.faces)]}
        assert {tuple(p) for p in seam} <= kept  # every outline vertex of the atlas's chart is still there
        # lat-long coordinates of each vertex against its uv, away from the seam and poles where u wraps
        p = mesh.positions.astype(np.float64)
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        u = np.mod(np.arctan2(p[:, 1], p[:, 0]) / (2 * np.pi), 1.0)
        v = np.arccos(np.clip(p[:, 2], -1, 1)) / np.pi
        inner = (mesh.uvs[:, 0] > 0.02) & (mesh.uvs[:, 0] < 0.98) & (v > 0.05) & (v < 0.95)
        assert inner.sum() > 20
        assert np.abs(mesh.uvs[inner, 0] - u[inner]).max() < 0.01
        assert np.abs(mesh.uvs[inner, 1] - v[inner]).max() < 0.01
        assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)


def test_projected_error_and_bad_step():
    assert projected_error(0.01, focal=500.0, scale=2.0, depth=10.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="step"):
        detail_levels(SPHERE, step=1)


def _border_vertices(faces: np.ndarray) -> np.ndarray:
    """Vertices of edges that only one face uses."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return np.unique(unique[counts == 1])
