"""Quadric edge collapse: reaches the target, keeps the shape, and keeps closed manifolds closed (cutting the
small handles that would stop it, or keeping the genus when asked)."""

from __future__ import annotations

import numba
import numpy as np
import trimesh

from strata.capture import mi_surface
from strata.capture.hull import HullConfig, visual_hull
from strata.eval.volume import volume_iou
from strata.model import simplify
from strata.model.displacement_bake import nonmanifold_edges
from strata.model.simplify import decimate, decimate_piece
from strata.synthetic.turntable import render_view, turntable_cameras


def test_decimate_reaches_the_target_and_keeps_the_shape():
    s = trimesh.creation.icosphere(5)  # 20480 faces
    v, f = decimate(s.vertices, s.faces, 2000)
    assert len(f) == 2000
    small = trimesh.Trimesh(v, f, process=False)
    assert small.is_watertight and small.euler_number == 2
    assert abs(small.volume - s.volume) < 0.01 * s.volume


def test_topology_is_kept_on_a_torus():
    t = trimesh.creation.torus(1.0, 0.3, major_sections=96, minor_sections=48)
    v, f = decimate(t.vertices, t.faces, 400)
    small = trimesh.Trimesh(v, f, process=False)
    assert len(f) <= 400 and small.is_watertight and small.euler_number == 0


def test_small_meshes_come_back_unchanged():
    s = trimesh.creation.icosphere(1)
    _, f = decimate(s.vertices, s.faces, 10_000)
    assert len(f) == len(s.faces)


def test_a_visual_hull_stays_watertight_at_every_target():
    cams = turntable_cameras(16, (200, 150))
    hull = visual_hull(cams, [render_view(c)[:, :, 3] >= 128 for c in cams], HullConfig(resolution=96))
    for target in (500, 3000, 20000):
        v, f = decimate(hull.mesh.positions, hull.mesh.faces, target)
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and nonmanifold_edges(f) == 0, target
        assert len(f) <= target
        assert volume_iou(v, f, hull.mesh.positions, hull.mesh.faces) > (0.985 if target >= 3000 else 0.97)
    assert np.isfinite(v).all()


def _pinhole_hull():
    """A hull drilled through by tunnels a cell or two wide: silhouettes of a disk with three pinholes."""
    cams = turntable_cameras(8, (160, 120))
    yy, xx = np.mgrid[:120, :160]
    masks = []
    for k in range(len(cams)):
        mask = (xx - 80) ** 2 + (yy - 60) ** 2 <= 45**2
        for dx in (-20, 0, 20) if k % 2 == 0 else ():
            mask &= (xx - 80 - dx) ** 2 + (yy - 60) ** 2 > 2.0**2
        masks.append(mask)
    return visual_hull(cams, masks, HullConfig(resolution=64)).mesh


def test_small_handles_are_cut_so_the_target_is_reached():
    hull = _pinhole_hull()
    full = trimesh.Trimesh(hull.positions, hull.faces, process=False)
    assert full.is_watertight and full.euler_number < -20  # many handles
    v, f = decimate(hull.positions, hull.faces, 300)
    cut = trimesh.Trimesh(v, f, process=False)
    assert len(f) <= 300
    assert cut.is_watertight and cut.is_winding_consistent and nonmanifold_edges(f) == 0
    assert cut.euler_number > full.euler_number  # handles were cut (each cut raises χ by 2)
    assert len(np.unique(v, axis=0)) == len(v)  # the two sides of every cut have moved apart
    iou = volume_iou(v, f, hull.positions, hull.faces)
    assert iou > 0.85
    # Keeping the genus (and every piece): the handles stop the collapse above the target, at a worse shape.
    v0, f0 = decimate(hull.positions, hull.faces, 300, max_loop=0, speck=0)
    kept = trimesh.Trimesh(v0, f0, process=False)
    assert kept.is_watertight and kept.euler_number == full.euler_number and kept.body_count == full.body_count
    assert len(f0) > 300 and volume_iou(v0, f0, hull.positions, hull.faces) < iou


def test_specks_are_dropped_unless_asked_to_keep_them():
    body = trimesh.creation.icosphere(4)
    rng = np.random.default_rng(0)
    specks = [trimesh.creation.icosphere(1, radius=0.01).apply_translation(c) for c in rng.uniform(1.2, 2, (20, 3))]
    mesh = trimesh.util.concatenate([body, *specks])
    v, f = decimate(mesh.vertices, mesh.faces, 500)
    small = trimesh.Trimesh(v, f, process=False)
    assert small.body_count == 1 and small.is_watertight and len(f) <= 500
    assert abs(small.volume - body.volume) < 0.02 * body.volume
    v, f = decimate(mesh.vertices, mesh.faces, 500, speck=0)
    assert trimesh.Trimesh(v, f, process=False).body_count == 21


def test_a_hull_decimated_slab_by_slab_is_closed_and_keeps_the_shape(monkeypatch):
    """Each slab decimated as it is made (its border kept), the slabs joined, then decimated to the target."""
    cams = turntable_cameras(16, (200, 150))
    masks = [render_view(c)[:, :, 3] >= 128 for c in cams]
    full = visual_hull(cams, masks, HullConfig(resolution=96)).mesh
    monkeypatch.setattr(mi_surface, "SLAB_FACES", 10_000)
    slabs = []

    def reduce(v, f, share):
        slabs.append(len(f))
        return decimate_piece(v, f, round(16 * 2000 * share))

    joined = visual_hull(cams, masks, HullConfig(resolution=96), reduce=reduce).mesh
    assert len(slabs) > 5 and sum(slabs) == len(full.faces) and len(joined.faces) < len(full.faces) / 2
    for v, f in ((joined.positions, joined.faces), decimate(joined.positions, joined.faces, 2000)):
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and nonmanifold_edges(f) == 0
        assert volume_iou(v, f, full.positions, full.faces) > 0.985
    assert len(f) <= 2000


def test_a_large_mesh_is_decimated_in_parts_the_same_on_any_number_of_threads(monkeypatch):
    """Asked to, past 8× the target the mesh is cut into four slices decimated on threads with their borders
    locked, then joined: closed, manifold, the shape kept, and the slices fixed, so one thread gives the same mesh
    as two. A target whose slices would be crowded by their locked borders is decimated whole, and so is every
    mesh when not asked."""
    cams = turntable_cameras(16, (200, 150))
    hull = visual_hull(cams, [render_view(c)[:, :, 3] >= 128 for c in cams], HullConfig(resolution=96)).mesh
    pieces = []
    monkeypatch.setattr(simplify, "decimate_piece", lambda *a, **k: pieces.append(len(a[1])) or decimate_piece(*a, **k))
    threads = numba.get_num_threads()
    results = []
    for n in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        numba.set_num_threads(n)
        try:
            results.append(decimate(hull.positions, hull.faces, 5000, in_parts=True))
        finally:
            numba.set_num_threads(threads)
    assert len(pieces) == 8 and sum(pieces) == 2 * len(hull.faces)  # four slices, twice
    (v, f), (v2, f2) = results
    np.testing.assert_array_equal(f, f2)
    np.testing.assert_array_equal(v, v2)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert len(f) <= 5000 and mesh.is_watertight and mesh.is_winding_consistent and nonmanifold_edges(f) == 0
    assert volume_iou(v, f, hull.positions, hull.faces) > 0.99
    pieces.clear()
    decimate(hull.positions, hull.faces, 1000, in_parts=True)
    decimate(hull.positions, hull.faces, 5000)
    assert not pieces
