"""Displacement baking: the displaced surface lies on the high mesh, LOD on a sphere, the .glb round trip."""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest
import trimesh

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh, quad
from strata.exchange.model_file import DISPLACEMENT, read_displaced_glb, write_displaced_glb
from strata.model.displacement_bake import (
    DisplacementMap,
    TriangleGrid,
    bake_displacement,
    surface_distance,
    tangent_space_normals,
    vertex_tangents,
)
from strata.model.simplify import decimate
from strata.model.texture_warp import surface_map


def _mesh(t: trimesh.Trimesh) -> TriangleMesh:
    return TriangleMesh(t.vertices, t.faces).validated()


def _displaced(dmap: DisplacementMap):
    s = surface_map(dmap.base, dmap.size)
    return s, dmap.surface_at(s.face, s.bary, dmap.height.reshape(-1)[s.texel].astype(np.float64))


@pytest.fixture(scope="module")
def sphere_map() -> DisplacementMap:
    return bake_displacement(_mesh(trimesh.creation.icosphere(5)), _mesh(trimesh.creation.icosphere(1)), 128)


@pytest.fixture(scope="module")
def bunny(bunny_dir):
    high = trimesh.load(bunny_dir / "bun_zipper.ply", process=False)
    used = np.unique(high.faces)
    remap = np.full(len(high.vertices), -1)
    remap[used] = np.arange(len(used))
    high = TriangleMesh(high.vertices[used], remap[high.faces]).validated()
    v, f = decimate(high.positions, high.faces, 948)
    return high, bake_displacement(high, TriangleMesh(v, f), 128)


def test_grid_finds_the_nearest_crossing_like_brute_force():
    rng = np.random.default_rng(3)
    blob = trimesh.creation.icosphere(2)
    blob.vertices *= 1 + 0.2 * rng.random((len(blob.vertices), 1))
    mesh = _mesh(blob)
    grid = TriangleGrid.build(mesh)
    points = rng.uniform(-1.3, 1.3, (400, 3))
    dirs = rng.normal(size=(400, 3)) * rng.uniform(0.3, 1.0, (400, 1))
    t, face, _ = grid.cast(points, dirs, 0.8)
    # brute force: every triangle, both directions, smallest |t| with |t·d| ≤ 0.8 (numpy Möller–Trumbore)
    tri = mesh.positions.astype(np.float64)[mesh.faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    for i in range(len(points)):
        p = np.cross(dirs[i], e2)
        det = np.einsum("ij,ij->i", e1, p)
        s = points[i] - tri[:, 0]
        u = np.einsum("ij,ij->i", s, p) / det
        q = np.cross(s, e1)
        v = q @ dirs[i] / det
        tt = np.einsum("ij,ij->i", e2, q) / det
        ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (np.abs(tt) * np.linalg.norm(dirs[i]) <= 0.8)
        if not ok.any():
            assert face[i] == -1, i
            continue
        assert face[i] >= 0, i
        assert abs(abs(t[i]) - np.abs(tt[ok]).min()) < 1e-9, i
        hit = points[i] + t[i] * dirs[i]
        a, b, c = tri[face[i]]
        n = np.cross(b - a, c - a)
        assert abs((hit - a) @ n) / np.linalg.norm(n) < 1e-9
    assert 50 < (face >= 0).sum() < 390  # both hits and misses were tested


def test_lod_sphere_the_displaced_coarse_sphere_lies_on_the_sphere(sphere_map):
    assert sphere_map.hit_fraction == 1.0
    s, displaced = _displaced(sphere_map)
    flat_error = np.abs(np.linalg.norm(s.points, axis=1) - 1).max()
    radius_error = np.abs(np.linalg.norm(displaced, axis=1) - 1).max()
    assert flat_error > 0.05  # the icosphere(1) alone is far from round
    assert radius_error < 5e-4  # icosphere(5)'s own sag is 3e-4
    # the normal map is the sphere's: radial
    n = sphere_map.normals.reshape(-1, 3)[s.texel]
    assert np.einsum("ij,ij->i", n, displaced / np.linalg.norm(displaced, axis=1, keepdims=True)).min() > 0.999
    assert 0.03 < sphere_map.scale < 0.15


def test_face_ranges_hold_the_bilinear_surface(sphere_map):
    s, _ = _displaced(sphere_map)
    d = sphere_map.height.reshape(-1)[s.texel]
    lo, hi = sphere_map.face_range[s.face].T
    assert (lo <= d).all() and (d <= hi).all()
    # bilinear look-ups at random points of every triangle stay inside its range
    from strata.model.texture_warp import bilinear_at

    rng = np.random.default_rng(1)
    base, (h, w) = sphere_map.base, sphere_map.size
    faces = np.repeat(np.arange(len(base.faces)), 50)
    bary = rng.dirichlet([1, 1, 1], len(faces))
    uv = np.einsum("ni,nij->nj", bary, base.uvs.astype(np.float64)[base.faces[faces]])
    sampled = bilinear_at(sphere_map.height[..., None], uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5)[:, 0]
    lo, hi = sphere_map.face_range[faces].T
    assert (lo <= sampled + 1e-7).all() and (sampled <= hi + 1e-7).all()
    width = sphere_map.face_range[:, 1] - sphere_map.face_range[:, 0]
    assert np.median(width) < 0.9 * 2 * sphere_map.scale  # tighter than the global volume


def test_bunny_displaced_surface_lies_on_the_scan(bunny):
    high, dmap = bunny
    assert dmap.hit_fraction > 0.99
    s, displaced = _displaced(dmap)
    direction = np.einsum("ni,nij->nj", s.bary, dmap.base.normals.astype(np.float64)[dmap.base.faces[s.face]])
    rng = np.random.default_rng(0)
    pick = rng.choice(len(displaced), 3000, replace=False)
    distance = surface_distance(displaced[pick], high)
    moved = np.abs(dmap.height.reshape(-1)[s.texel[pick]]) * np.linalg.norm(direction[pick], axis=1)
    diagonal = np.linalg.norm(np.ptp(high.positions, axis=0))
    # 99 % of texels hit; the few filled ones sit off the surface
    assert np.percentile(distance, 99) < 1e-6 * diagonal
    assert np.median(moved) > 100 * np.percentile(distance, 99)  # the displacement is not nothing


def test_glb_round_trip_keeps_the_map_within_16_bit(tmp_path, bunny):
    _, dmap = bunny
    path = write_displaced_glb(tmp_path / "b.glb", dmap)
    back = read_displaced_glb(path)
    assert abs(back.scale - dmap.scale) <= dmap.scale / 65535
    # half a 16-bit step of the [−scale, scale] range, plus float32 rounding (≈ 1e-3 of a step at these heights)
    assert np.abs(back.height - dmap.height).max() <= dmap.scale / 65535 * 1.01
    np.testing.assert_array_equal(back.face_range, dmap.face_range)
    assert np.einsum("ijk,ijk->ij", back.normals, dmap.normals).min() > 0.99
    for name in ("positions", "faces", "uvs", "normals"):
        np.testing.assert_array_equal(getattr(back.base, name), getattr(dmap.base, name))
    gltf = pygltflib.GLTF2().load(str(path))
    assert DISPLACEMENT in gltf.materials[0].extensions and gltf.materials[0].normalTexture is not None
    assert len(trimesh.load(path, force="mesh").faces) == len(dmap.base.faces)


def test_tangents_follow_u_and_up_the_image():
    t = vertex_tangents(quad(2.0, 1.0))
    np.testing.assert_allclose(t, np.tile([1, 0, 0, 1], (4, 1)), atol=1e-6)
    flipped = quad(2.0, 1.0)
    mirrored = TriangleMesh(flipped.positions, flipped.faces, flipped.uvs * [-1, 1] + [1, 0], flipped.normals)
    np.testing.assert_allclose(vertex_tangents(mirrored), np.tile([-1, 0, 0, -1], (4, 1)), atol=1e-6)


def test_tangent_space_normal_of_the_base_itself_is_straight_up(sphere_map):
    s = surface_map(sphere_map.base, sphere_map.size)
    n = np.einsum("ni,nij->nj", s.bary, sphere_map.base.normals.astype(np.float64)[sphere_map.base.faces[s.face]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    normals = np.zeros((sphere_map.size[0] * sphere_map.size[1], 3), np.float32)
    normals[s.texel] = n
    flat = DisplacementMap(sphere_map.base, sphere_map.height, normals.reshape(*sphere_map.size, 3),
                           sphere_map.face_range)
    local = tangent_space_normals(flat).reshape(-1, 3)[s.texel]
    assert local[:, 2].min() > 0.9999
    # the sphere's own normals tilt away from the flat facets' interpolated normals only a little
    assert tangent_space_normals(sphere_map).reshape(-1, 3)[s.texel][:, 2].min() > 0.9


def test_refusals():
    high = _mesh(trimesh.creation.icosphere(3))
    far = _mesh(trimesh.creation.icosphere(1).apply_translation([0.5, 0, 0]))
    with pytest.raises(InputError, match=r"positions: the base is 0\.5\d* from high"):
        bake_displacement(high, far, 64)
    box = trimesh.creation.box()
    fin = TriangleMesh(box.vertices, np.concatenate([box.faces, box.faces[:1, [0, 2, 1]], [[0, 1, 7]]]))
    with pytest.raises(InputError, match="not manifold"):
        bake_displacement(high, fin, 64)
    flat = TriangleMesh(high.positions[:3], np.array([[0, 0, 1], [1, 1, 2]]))
    with pytest.raises(InputError, match="uvs: the base has no texture coordinates and cannot be atlased"):
        bake_displacement(high, flat, 64)
    outside = TriangleMesh(high.positions, high.faces, np.full((len(high.positions), 2), 1.5))
    with pytest.raises(InputError, match=r"uvs: texture coordinates outside \[0, 1\]"):
        bake_displacement(high, outside, 64)
