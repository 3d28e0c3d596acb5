"""The normal AOV (issue 15, part 4): camera-frame normals turned toward the camera, for every model kind."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures.displacement_maps import sphere_map

from strata.cli import main
from strata.core.camera import intrinsics, look_at
from strata.core.mesh import uv_sphere
from strata.exchange.model_file import write_displaced_glb
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene, SceneObject

CAMERA = look_at(np.array([0.4, 0.8, 3.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]), intrinsics(70.0, 80, 60), 80, 60)


def _true_sphere_normals(frame, camera):
    """The unit sphere-about-the-origin normal at each hit pixel, in camera axes, from the frame's depth."""
    rows, cols = np.nonzero(frame.mask)
    rays = np.stack([cols, rows, np.ones_like(cols)], axis=1) @ np.linalg.inv(camera.K).T
    points_c = rays * frame.depth[frame.mask][:, None]
    centre_c = camera.to_camera(np.zeros((1, 3)))[0]
    n = points_c - centre_c
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", a, b), -1, 1)))


@pytest.mark.parametrize("technique", ["software", pytest.param("single", marks=pytest.mark.gpu)])
def test_a_meshs_normals_are_its_surface_normals_in_camera_axes(technique):
    scene = Scene((SceneObject(uv_sphere(1.0, 24, 48)),), (DirectionalLight(np.array([0.0, 0.0, 1.0])),))
    renderer = FrameRenderer(technique)
    try:
        frame = renderer.render(scene, CAMERA, normals=True)
    finally:
        renderer.release()
    n = frame.normal[frame.mask]
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5) and not frame.normal[~frame.mask].any()
    assert (n[:, 2] < 0.05).all()  # toward the camera (camera z forward)
    errors = _angles(n, _true_sphere_normals(frame, CAMERA))
    assert np.percentile(errors, 95) < 3.0  # interpolated vertex normals of a 24×48 sphere


@pytest.mark.parametrize("caster", ["software-tetra", pytest.param("tetra", marks=pytest.mark.gpu)])
def test_a_displaced_objects_normals_come_from_its_normal_map_at_the_hits(caster):
    dmap = sphere_map(2, 128)
    scene = Scene((SceneObject.displaced(dmap),), (DirectionalLight(np.array([0.0, 0.0, 1.0])),))
    camera = look_at(np.array([0.0, 0.5, 4.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), intrinsics(70.0, 80, 60),
                     80, 60)
    renderer = FrameRenderer(caster)
    try:
        frame = renderer.render(scene, camera, normals=True)
    finally:
        renderer.release()
    assert frame.mask.sum() > 500
    errors = _angles(frame.normal[frame.mask], _true_sphere_normals(frame, camera))
    assert np.percentile(errors, 95) < 3.0  # the map holds the displaced sphere's normals


def test_render_writes_the_normal_map_beside_the_picture(tmp_path):
    dmap = sphere_map(1, 64)
    model = write_displaced_glb(tmp_path / "d.glb", dmap)
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps([CAMERA.with_name("v.png").to_dict()]))
    out = tmp_path / "out"
    assert main(["render", str(model), "--cameras", str(cams), "--technique", "software-tetra", "--aov",
                 "normal,mask", "-o", str(out)]) == 0
    normal = np.load(out / "v.normal.npy")
    assert normal.shape == (60, 80, 3) and normal.dtype == np.float32
    inside = np.linalg.norm(normal, axis=2) > 0
    assert inside.sum() > 300 and np.allclose(np.linalg.norm(normal[inside], axis=1), 1, atol=1e-5)
