"""The .glb model file: what is read back is what was stored, and other glTF readers open it."""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest
import trimesh
from fixtures.lit_captures import relief_capture

from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.eval.relight import to_surface_frame
from strata.exchange.model_file import EXTENSION, UNLIT, read_model_glb, write_model_glb
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relightable import fit_relightable


@pytest.fixture(scope="module")
def model():
    photos, lights = relief_capture(count=12, size=20)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    return fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(5, 2, 2))), lights


def test_round_trip_gives_back_the_stored_model(tmp_path, model):
    relightable, lights = model
    path = write_model_glb(tmp_path / "m.glb", relightable.stored())
    back = read_model_glb(path)
    assert back.basis_counts == (5, 2, 2)
    for light in to_surface_frame(lights[:4]):
        np.testing.assert_allclose(back.texture_at(light), relightable.stored().texture_at(light), atol=1e-6)
        # storage costs little against the float model
        assert np.abs(back.texture_at(light) - relightable.texture_at(light)).max() < 0.02


def test_other_gltf_readers_open_it_and_see_the_mean_texture(tmp_path, model):
    path = write_model_glb(tmp_path / "m.glb", model[0].stored())
    scene = trimesh.load(path)
    mesh = next(iter(scene.geometry.values()))
    assert len(mesh.faces) == 2 and mesh.visual.material.baseColorTexture.size == (20, 20)
    gltf = pygltflib.GLTF2().load(str(path))
    assert gltf.extensionsUsed == [EXTENSION]
    assert EXTENSION in gltf.materials[0].extensions


def test_unlit_marks_the_material_and_reads_back_the_same_model(tmp_path, model):
    stored = model[0].stored()
    lit, unlit = write_model_glb(tmp_path / "lit.glb", stored), write_model_glb(tmp_path / "u.glb", stored, unlit=True)
    gltf = pygltflib.GLTF2().load(str(unlit))
    assert gltf.extensionsUsed == [EXTENSION, UNLIT] and not gltf.extensionsRequired
    assert gltf.materials[0].extensions[UNLIT] == {} and EXTENSION in gltf.materials[0].extensions
    assert gltf.materials[0].pbrMetallicRoughness.baseColorTexture.index == 0  # the fallback stays for the spec
    assert UNLIT not in (pygltflib.GLTF2().load(str(lit)).extensionsUsed or [])
    a, b = read_model_glb(lit), read_model_glb(unlit)
    np.testing.assert_array_equal(a.texture_at(np.array([0.0, 0.0, 1.0])), b.texture_at(np.array([0.0, 0.0, 1.0])))


def test_not_a_model_file(tmp_path):
    bad = tmp_path / "x.glb"
    bad.write_bytes(b"hello world, not a glb at all")
    with pytest.raises(InputError, match="header"):
        read_model_glb(bad)
    scene = trimesh.creation.box().scene()
    plain = tmp_path / "plain.glb"
    plain.write_bytes(scene.export(file_type="glb"))
    with pytest.raises(InputError, match=EXTENSION):
        read_model_glb(plain)


def test_a_view_dependent_sphere_keeps_its_mesh_and_parameter(tmp_path):
    from strata.synthetic.glossy import GlossyModel

    model = GlossyModel(size=(16, 32), views=32, basis=(4, 1, 1), rings=6, segments=12).build().stored()
    back = read_model_glb(write_model_glb(tmp_path / "s.glb", model))
    assert back.parameter == "view" and back.lut.domain == "sphere"
    for name in ("positions", "faces", "uvs", "normals"):
        np.testing.assert_array_equal(getattr(back.mesh, name), getattr(model.mesh, name))
    d = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    np.testing.assert_allclose(back.texture_at(d), model.texture_at(d), atol=1e-6)
    assert len(trimesh.load(tmp_path / "s.glb", force="mesh").faces) == len(model.mesh.faces)
