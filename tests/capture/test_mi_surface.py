"""The generated cube table and the extracted surface: closed, manifold, oriented outward, exact vertices; made
in slabs, the same surface."""

from __future__ import annotations

import numpy as np
import trimesh

from strata.capture import mi_surface
from strata.capture.marching_intersections import Grid, carve, initial_hull
from strata.capture.mi_surface import EDGES, extract_surface, triangle_table
from strata.model.simplify import decimate_piece


def test_table_uses_only_mixed_edges_and_empty_for_uniform_cubes():
    counts, table = triangle_table()
    assert counts[0] == 0 and counts[255] == 0
    for cfg in range(1, 255):
        assert counts[cfg] > 0
        for tri in table[cfg, : counts[cfg]]:
            for e in tri:
                c0, c1, _ = EDGES[e]
                assert (cfg >> c0) & 1 != (cfg >> c1) & 1


def test_every_configuration_gives_a_closed_oriented_surface():
    """A single cube of any configuration, embedded in empty space, must yield a closed surface."""
    for cfg in range(1, 255):
        occ = np.array([(cfg >> c) & 1 for c in range(8)], dtype=bool)
        mask_points = {(c & 1, (c >> 1) & 1, (c >> 2) & 1): occ[c] for c in range(8)}
        mesh = _mesh_of_points(mask_points)
        assert mesh.is_watertight, cfg
        assert mesh.is_winding_consistent, cfg
        assert mesh.volume > 0, cfg


def _mesh_of_points(points):
    """Build an MI hull whose grid samples are inside exactly at ``points`` (a 2×2×2 block in a 4³ grid)."""
    grid = Grid(np.zeros(3), np.full(3, 3.0), 4)
    hull = initial_hull(grid)
    n = grid.n
    for fam in hull.families:
        a = fam.axis
        b, c = (a + 1) % 3, (a + 2) % 3
        rows, offsets = [], [0]
        for r in range(n * n):
            j, k = r // n, r % n
            for ia in range(n):
                p = [0, 0, 0]
                p[a], p[b], p[c] = ia, j, k
                key = (p[0] - 1, p[1] - 1, p[2] - 1)
                if points.get(key, False):
                    rows.append([ia - 0.3, ia + 0.3])
            offsets.append(len(rows))
        fam.offsets = np.array(offsets, dtype=np.int64)
        fam.bounds = np.array(rows, dtype=np.float64).reshape(-1, 2)
    s = extract_surface(hull)
    return trimesh.Trimesh(s.vertices, s.faces, process=False)


def test_sphere_hull_is_a_closed_genus_zero_surface_with_exact_vertices(sphere_views):
    cams, masks = sphere_views
    grid = Grid(np.full(3, -1.2), np.full(3, 1.2), 64)
    surface = extract_surface(carve(grid, cams, masks, line_tolerance=0.0))
    mesh = trimesh.Trimesh(surface.vertices, surface.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.euler_number == 2
    assert surface.interpolated_vertices == 0
    # The hull of a unit sphere from 12 views contains the sphere and is only slightly larger.
    assert 4 / 3 * np.pi < mesh.volume < 1.05 * 4 / 3 * np.pi
    r = np.linalg.norm(surface.vertices, axis=1)
    assert r.min() > 0.99 and np.median(r) < 1.03


def _faces_by_position(vertices: np.ndarray, faces: np.ndarray) -> set[tuple]:
    """Each face as the rotation of its corner positions that starts at the smallest (orientation kept)."""
    out = set()
    for f in faces:
        corners = [tuple(vertices[i]) for i in f]
        k = corners.index(min(corners))
        out.add(tuple(corners[k:] + corners[:k]))
    return out


def test_a_streamed_surface_joins_its_slabs_into_the_same_surface(sphere_views, monkeypatch):
    cams, masks = sphere_views
    hull = carve(Grid(np.full(3, -1.2), np.full(3, 1.2), 40), cams, masks, line_tolerance=0.0)
    whole = extract_surface(hull)
    monkeypatch.setattr(mi_surface, "SLAB_FACES", 1000)
    slabs = []

    def keep(vertices, faces, share):
        slabs.append(share)
        return vertices, faces, np.arange(len(vertices))

    streamed = extract_surface(hull, keep)
    assert len(slabs) > 5 and abs(sum(slabs) - 1) < 1e-9
    assert len(streamed.vertices) == len(whole.vertices) and len(streamed.faces) == len(whole.faces)
    assert _faces_by_position(streamed.vertices, streamed.faces) == _faces_by_position(whole.vertices, whole.faces)


def test_slabs_reduced_on_two_threads_join_as_on_one(sphere_views, monkeypatch):
    """The slabs are decimated on worker threads; the joined surface must not depend on how many."""
    cams, masks = sphere_views
    hull = carve(Grid(np.full(3, -1.2), np.full(3, 1.2), 40), cams, masks, line_tolerance=0.0)
    monkeypatch.setattr(mi_surface, "SLAB_FACES", 1000)
    reduce = lambda v, f, share: decimate_piece(v, f, max(4, round(2000 * share)))  # noqa: E731
    joined = []
    for threads in (1, 2):
        monkeypatch.setattr(mi_surface.numba, "get_num_threads", lambda t=threads: t)
        joined.append(extract_surface(hull, reduce))
    np.testing.assert_array_equal(joined[0].vertices, joined[1].vertices)
    np.testing.assert_array_equal(joined[0].faces, joined[1].faces)
    assert len(joined[0].faces) < 4000 and trimesh.Trimesh(joined[0].vertices, joined[0].faces).is_watertight


def test_the_whole_surface_emitted_in_runs_on_threads_is_the_one_emitted_at_once(sphere_views, monkeypatch):
    cams, masks = sphere_views
    hull = carve(Grid(np.full(3, -1.2), np.full(3, 1.2), 40), cams, masks, line_tolerance=0.0)
    whole = extract_surface(hull)
    monkeypatch.setattr(mi_surface, "SLAB_FACES", 700)
    monkeypatch.setattr(mi_surface.numba, "get_num_threads", lambda: 2)
    runs = extract_surface(hull)
    np.testing.assert_array_equal(runs.vertices, whole.vertices)
    np.testing.assert_array_equal(runs.faces, whole.faces)

