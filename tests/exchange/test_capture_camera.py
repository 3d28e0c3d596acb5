"""The capture camera and image plane of a relightable model file (strata.exchange.capture_camera)."""

from __future__ import annotations

import json
import struct
from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.eval.relight import to_surface_frame
from strata.exchange.capture_camera import quaternion
from strata.exchange.model_file import read_any_glb, write_model_glb
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import image_plane
from strata.model.orientation import capture_orientation
from strata.model.relightable import fit_relightable
from tests.fixtures.lit_captures import relief_capture

CAMERA = Camera(np.array([[30.0, 0.5, 11.0], [0.0, 27.0, 8.5], [0.0, 0.0, 1.0]]),
                Rotation.from_euler("xyz", [-15, 35, 100], degrees=True).as_matrix(), np.array([0.3, 0.1, 2.0]),
                20, 16)


@pytest.fixture(scope="module")
def placed(tmp_path_factory):
    photos, lights = relief_capture(count=8, size=20)
    photos = [p[:16] for p in photos]
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    model = fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(3, 1, 1)), 8).stored()
    plane = image_plane(CAMERA)
    path = tmp_path_factory.mktemp("placed") / "placed.glb"
    write_model_glb(path, replace(model, mesh=plane.quad()), capture_orientation([CAMERA], plane.translation), plane)
    return path


def test_quaternions_are_unit_with_a_non_negative_w():
    for angles in ([0, 0, 0], [10, 200, -30], [180, 0, 0], [90, 90, 90]):
        m = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
        q = np.array(quaternion(m))
        assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), m, atol=1e-12)


def test_the_file_round_trips_the_camera_and_the_plane(placed):
    stored = read_any_glb(placed)
    camera = stored.plane.camera
    np.testing.assert_allclose(camera.K, CAMERA.K, atol=1e-12)
    np.testing.assert_allclose(camera.R, CAMERA.R, atol=1e-12)
    np.testing.assert_allclose(camera.t, CAMERA.t, atol=1e-12)
    assert (camera.width, camera.height) == (20, 16) and stored.plane.depth == pytest.approx(2.0)


def test_a_gltf_viewer_sees_the_quad_in_the_photo_and_standing_up(placed):
    """trimesh applies the node tree as any glTF viewer does: undoing the root's +Y-up rotation gives the capture
    world, where the capture's camera sees the quad's corners at the image's corners."""
    scene = trimesh.load(placed, force="scene")
    (name,) = scene.geometry
    node = next(n for n in scene.graph.nodes_geometry if scene.graph[n][1] == name)
    matrix, _ = scene.graph[node]
    gltf_world = trimesh.transform_points(scene.geometry[name].vertices, matrix)
    up_rotation = read_any_glb(placed).rotation
    capture_world = gltf_world @ up_rotation  # x_capture = Mᵀ x_gltf
    uv, depth = CAMERA.project(capture_world)
    corners = {(round(u, 3), round(v, 3)) for u, v in uv}
    assert corners == {(-0.5, -0.5), (19.5, -0.5), (19.5, 15.5), (-0.5, 15.5)}
    np.testing.assert_allclose(depth, 2.0, rtol=1e-5)
    # +Y up in the viewer: the image's up (−y of the camera) points along +Y, the quad faces +Z's side
    image_up = up_rotation @ -CAMERA.R[1]
    assert image_up[1] > 0.99


def _edited(path, tmp_path, edit):
    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n])
    edit(doc)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + n:]
    out = tmp_path / "edited.glb"
    out.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + len(rest))
                    + struct.pack("<II", len(text), 0x4E4F534A) + text + rest)
    return out


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d["nodes"][1].update(translation=[5.0, 0.0, 0.0]), "nodes[1]"),
    (lambda d: d["nodes"][2]["extras"].update(depth=0.0), "nodes[2].extras.depth"),
    (lambda d: d["nodes"][2]["extras"].update(depth=1e300), "nodes[2].extras.depth"),
    (lambda d: d["nodes"][2]["extras"]["K"][1].__setitem__(1, -3.0), "capture.K"),
    (lambda d: d["nodes"][0].update(children=[1]), "nodes[0].children"),
    (lambda d: d["nodes"][0].update(children=[1, 7]), "nodes[0].children[1]"),
    (lambda d: d["nodes"][2]["extras"].update(depthSource="guess"), "nodes[2].extras.depthSource"),
    (lambda d: d["nodes"][2].pop("extras"), "nodes[2].extras"),
])
def test_a_bad_placement_names_its_field(placed, tmp_path, edit, field):
    with pytest.raises(InputError) as info:
        read_any_glb(_edited(placed, tmp_path, edit))
    assert info.value.field.startswith(field)
