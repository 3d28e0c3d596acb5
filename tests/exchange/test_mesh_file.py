"""Mesh files through trimesh: texture coordinates come out with Strata's (glTF's) top-left origin, so a
textured OBJ or PLY in a scene renders the right way up."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from strata.cli.displace import read_mesh
from strata.core.camera import intrinsics, look_at
from strata.exchange.scene_file import load_scene
from strata.render.frame_renderer import FrameRenderer

CORNERS = [(-1, -1), (1, -1), (1, 1), (-1, 1)]  # world x, y of the quad; +y up; in OBJ/PLY terms the uv is the same
OBJ = ("mtllib quad.mtl\n" + "".join(f"v {x} {y} 0\n" for x, y in CORNERS)
       + "".join(f"vt {(x + 1) / 2} {(y + 1) / 2}\n" for x, y in CORNERS) + "usemtl m\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
MTL = "newmtl m\nKd 1 1 1\nmap_Kd tex.png\n"
PLY = ("ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex 4\nproperty float x\nproperty float y\n"
       "property float z\nproperty float s\nproperty float t\nelement face 2\nproperty list uchar int vertex_indices\n"
       "end_header\n" + "".join(f"{x} {y} 0 {(x + 1) / 2} {(y + 1) / 2}\n" for x, y in CORNERS)
       + "3 0 1 2\n3 0 2 3\n")


@pytest.fixture
def quad_files(tmp_path):
    """A unit quad facing +z as OBJ (+ MTL) and PLY, textured with an image whose top half is red and bottom
    half blue: in OBJ's and PLY's convention (v up) the red half belongs at the quad's top (+y)."""
    texture = np.zeros((4, 4, 3), np.uint8)
    texture[:2] = (255, 0, 0)
    texture[2:] = (0, 0, 255)
    Image.fromarray(texture).save(tmp_path / "tex.png")
    (tmp_path / "quad.obj").write_text(OBJ)
    (tmp_path / "quad.mtl").write_text(MTL)
    (tmp_path / "quad.ply").write_text(PLY)
    return tmp_path


@pytest.mark.parametrize("name", ["quad.obj", "quad.ply"])
def test_a_textured_mesh_in_a_scene_renders_the_right_way_up(quad_files, name):
    scene_file = quad_files / "scene.json"
    scene_file.write_text(json.dumps({"objects": [{"mesh": name}]}))
    camera = look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], intrinsics(40, 32, 32), 32, 32)  # image up = world +y
    colour = FrameRenderer("software").render(load_scene(scene_file), camera).colour
    top, bottom = colour[10, 16], colour[22, 16]
    assert top[0] > 0.1 and top[2] == 0 and bottom[2] > 0.1 and bottom[0] == 0, (top, bottom)


@pytest.mark.parametrize("name", ["quad.obj", "quad.ply"])
def test_every_mesh_reader_gives_the_same_texture_coordinates(quad_files, name):
    scene_mesh = load_scene(quad_files / name).objects[0].mesh
    displace_mesh = read_mesh(quad_files / name, "HIGH")
    np.testing.assert_array_equal(scene_mesh.uvs, displace_mesh.uvs)
    top = scene_mesh.positions[:, 1] > 0
    np.testing.assert_array_equal(scene_mesh.uvs[:, 1], np.where(top, 0.0, 1.0))  # v = 0 at the texture's top
