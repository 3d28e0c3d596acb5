from __future__ import annotations

import trimesh

from strata.model.simplify import decimate


def test_decimate_reaches_the_target_and_keeps_the_shape():
    s = trimesh.creation.icosphere(5)  # 20480 faces
    v, f = decimate(s.vertices, s.faces, 2000)
    assert 1900 <= len(f) <= 2000
    small = trimesh.Trimesh(v, f, process=False)
    assert abs(small.volume - s.volume) < 0.02 * s.volume


def test_small_meshes_come_back_unchanged():
    s = trimesh.creation.icosphere(1)
    _, f = decimate(s.vertices, s.faces, 10_000)
    assert len(f) == len(s.faces)
