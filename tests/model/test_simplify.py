"""Quadric edge collapse: reaches the target, keeps the shape, and keeps closed manifolds closed."""

from __future__ import annotations

import numpy as np
import trimesh

from strata.capture.hull import HullConfig, visual_hull
from strata.eval.volume import volume_iou
from strata.model.simplify import decimate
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
        assert mesh.is_watertight and mesh.is_winding_consistent, target
        assert len(f) <= 1.1 * target  # the hull has small handles: a few collapses are refused
        assert volume_iou(v, f, hull.mesh.positions, hull.mesh.faces) > (0.985 if target >= 3000 else 0.97)
    assert np.isfinite(v).all()
