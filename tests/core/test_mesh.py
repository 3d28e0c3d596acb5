"""Triangle meshes: validation names the bad field; the UV sphere and the quad are what they say."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh, quad, uv_sphere


def test_uv_sphere_is_closed_with_outward_unit_normals():
    mesh = uv_sphere(2.0, rings=8, segments=16)
    tm = trimesh.Trimesh(mesh.positions, mesh.faces, process=True)  # merges the seam and pole duplicates
    assert tm.is_watertight and tm.volume > 0  # consistently wound, outward
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(mesh.positions, 2.0 * mesh.normals, atol=1e-6)
    assert mesh.uvs.min() == 0 and mesh.uvs.max() == 1


def test_computed_vertex_normals_of_a_quad_face_plus_z():
    q = quad(2, 1)
    np.testing.assert_allclose(TriangleMesh(q.positions, q.faces).vertex_normals(), np.tile([0, 0, 1], (4, 1)))
    assert q.bounds()[1].tolist() == [1.0, 0.5, 0.0]


@pytest.mark.parametrize(("change", "field"), [
    ({"positions": np.zeros((3, 2))}, "positions"),
    ({"positions": np.full((4, 3), np.nan)}, "positions"),
    ({"faces": np.array([[0, 1, 9]])}, "faces"),
    ({"faces": np.zeros((0, 3), int)}, "faces"),
    ({"uvs": np.zeros((3, 2))}, "uvs"),
    ({"normals": np.full((4, 3), np.inf)}, "normals"),
])
def test_validation_names_the_field(change, field):
    q = quad(1, 1)
    parts = {"positions": q.positions, "faces": q.faces, "uvs": q.uvs, "normals": q.normals} | change
    with pytest.raises(InputError, match=f"m.ply: {field}"):
        TriangleMesh(**parts).validated("m.ply")


@pytest.mark.parametrize("index", [-1, 4, 2**40])
def test_an_out_of_range_face_index_is_named_not_wrapped(index):
    q = quad(1, 1)
    faces = q.faces.astype(np.int64)
    faces[1, 2] = index
    with pytest.raises(InputError, match=rf"m.ply: faces\[1\]: vertex index {index} is outside 0..3"):
        TriangleMesh(q.positions, faces).validated("m.ply")
