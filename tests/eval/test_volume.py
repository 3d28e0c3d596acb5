from __future__ import annotations

import numpy as np
import trimesh

from strata.eval.volume import volume_iou


def test_identical_shifted_and_nested_boxes():
    a = trimesh.creation.box((1, 1, 1))
    assert volume_iou(a.vertices, a.faces, a.vertices, a.faces) > 0.9999
    b = a.copy()
    b.apply_translation([0.5, 0, 0])  # overlap 0.5, union 1.5
    assert abs(volume_iou(a.vertices, a.faces, b.vertices, b.faces) - 1 / 3) < 0.01
    c = trimesh.creation.box((0.5, 0.5, 0.5))
    assert abs(volume_iou(a.vertices, a.faces, c.vertices, c.faces) - 0.125) < 0.01


def test_sphere_against_its_bounding_box():
    s = trimesh.creation.icosphere(5)
    box = trimesh.creation.box((2, 2, 2))
    expected = s.volume / 8.0
    assert abs(volume_iou(s.vertices, s.faces, box.vertices, box.faces) - expected) < 0.01
    assert np.isfinite(expected)
