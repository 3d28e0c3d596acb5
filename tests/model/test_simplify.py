from __future__ import annotations

import numpy as np
import trimesh

from strata.model.simplify import decimate, drop_folded_pairs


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


def test_folded_pairs_are_removed_and_a_closed_mesh_stays_closed():
    box = trimesh.creation.box((1, 1, 1))
    flap = np.array([[0, 1, 2], [0, 2, 1]]) + len(box.vertices)  # two faces back to back on 3 new vertices
    vertices = np.vstack([box.vertices, [[2, 0, 0], [3, 0, 0], [2, 1, 0]]])
    faces = np.vstack([box.faces, flap])
    v, f = drop_folded_pairs(vertices, faces)
    assert len(f) == len(box.faces) and len(v) == len(box.vertices)
    assert trimesh.Trimesh(v, f, process=False).is_watertight
