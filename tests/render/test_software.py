"""The CPU reference renderer: exact against the model's own texture, the Phong equation and analytic depth."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.lit_captures import relief_capture

from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.mesh import quad
from strata.core.rasterize import rasterize
from strata.eval.relight import psnr, to_surface_frame
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relightable import fit_relightable
from strata.render.sampling import sample_bilinear
from strata.render.scene import (
    DirectionalLight,
    Material,
    Scene,
    SceneObject,
    front_camera,
    model_direction,
    single_model_scene,
)
from strata.render.software import render
from strata.synthetic.glossy import GlossyModel


@pytest.fixture(scope="module")
def relightable():
    photos, lights = relief_capture(count=12, size=24)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    config = DynamicTextureConfig(basis=(5, 2, 2), factor=(1, 2, 3))
    return fit_relightable(linear, to_surface_frame(lights), config).stored(), to_surface_frame(lights)


def test_front_camera_sees_the_texture_texel_for_texel(relightable):
    model, lights = relightable
    for light in lights[:3]:
        frame = render(single_model_scene(model, light), front_camera(model.texture.size))
        assert frame.mask.all()
        np.testing.assert_allclose(frame.colour, model.texture_at(light), atol=1e-5)
        np.testing.assert_allclose(frame.depth, 4.0, rtol=1e-6)


def _tile_truth(glossy: GlossyModel, scene: Scene, camera) -> tuple[np.ndarray, np.ndarray]:
    """The tile's exact appearance at each pixel's surface point, seen from the camera."""
    mesh = scene.objects[0].mesh
    r = rasterize(mesh.positions, mesh.faces, camera)
    px = np.flatnonzero(r.mask.reshape(-1))
    b12 = r.bary.reshape(-1, 2)[px].astype(np.float64)
    bary = np.column_stack([1 - b12.sum(1), b12])
    corners = mesh.faces[r.face.reshape(-1)[px]]
    uv = np.einsum("ni,nij->nj", bary, mesh.uvs[corners])
    points = np.einsum("ni,nij->nj", bary, mesh.positions[corners].astype(np.float64))
    truth = np.zeros((camera.height * camera.width, 3), np.float32)
    truth[px] = glossy.appearance(uv, model_direction(scene.objects[0], scene, camera, points))
    return linear_to_srgb8(truth.reshape(camera.height, camera.width, 3)), r.mask


def test_per_pixel_view_direction_is_what_a_near_camera_needs():
    glossy = GlossyModel(shape="tile", exponent=20, basis=(8, 2, 2), views=256, lut_resolution=64, specular=0.8)
    scene = Scene((SceneObject.dynamic(glossy.build().stored()),))
    camera = look_at([0, -1.2, 1.2], [0, 0, 0], [0, 0, 1], intrinsics(90, 160, 120), 160, 120)
    truth, mask = _tile_truth(glossy, scene, camera)
    scores = {g: psnr(linear_to_srgb8(render(scene, camera, g).colour), truth, mask)
              for g in ("object", "vertex", "pixel")}
    assert scores["pixel"] > 40
    assert scores["pixel"] > scores["vertex"] + 10 > scores["object"] + 10


def test_phong_on_a_plane_follows_the_equation():
    light = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    material = Material(colour=(0.6, 0.4, 0.2), ambient=0.1, diffuse=0.7, specular=0.5, shininess=10)
    transform = np.eye(4)
    transform[:3, 3] = (0.1, 0.0, -0.2)
    scene = Scene((SceneObject(quad(2, 2), transform, material),), (DirectionalLight(light, (1.0, 0.9, 0.8)),),
                  ambient=(0.5, 0.5, 0.5))
    camera = look_at([0.5, -1.0, 1.5], [0, 0, 0], [0, 0, 1], intrinsics(80, 64, 48), 64, 48)
    frame = render(scene, camera)
    ys, xs = np.nonzero(frame.mask)
    assert len(ys) > 500
    # the world point of each pixel from its depth
    rays = np.linalg.solve(camera.K, np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64)).T
    world = (rays * frame.depth[ys, xs, None] - camera.t) @ camera.R
    np.testing.assert_allclose(world[:, 2], -0.2, atol=1e-5)
    view = camera.centre - world
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    n = np.array([0.0, 0.0, 1.0])
    r = 2 * (n @ light) * n - light
    rho = np.array(material.colour)
    expected = 0.1 * 0.5 * rho + np.array([1.0, 0.9, 0.8]) * (0.7 * rho * (n @ light)
                                                              + 0.5 * np.maximum(view @ r, 0)[:, None] ** 10)
    np.testing.assert_allclose(frame.colour[ys, xs], expected, atol=1e-5)
    assert (frame.colour[~frame.mask] == 0).all()


def test_the_nearer_object_hides_the_farther():
    near, far = np.eye(4), np.eye(4)
    near[:3, :3] *= 0.5
    near[2, 3], far[2, 3] = 0.5, -0.5
    red, blue = Material((1, 0, 0), ambient=1, diffuse=0), Material((0, 0, 1), ambient=1, diffuse=0)
    scene = Scene((SceneObject(quad(2, 2), far, blue), SceneObject(quad(2, 2), near, red)))
    camera = look_at([0, 0, 4], [0, 0, 0], [0, 1, 0], intrinsics(60, 48, 48), 48, 48)
    frame = render(scene, camera)
    assert (frame.colour[24, 24] == (1, 0, 0)).all() and (frame.colour[24, 13] == (0, 0, 1)).all()
    assert frame.depth[24, 24] == pytest.approx(3.5) and frame.depth[24, 13] == pytest.approx(4.5)


def test_bilinear_sampling_hits_texels_at_their_centres_and_clamps():
    image = np.random.default_rng(0).random((5, 7, 3)).astype(np.float32)
    rows, cols = np.meshgrid(np.arange(5), np.arange(7), indexing="ij")
    uv = np.stack([(cols.ravel() + 0.5) / 7, (rows.ravel() + 0.5) / 5], axis=1).astype(np.float32)
    np.testing.assert_allclose(sample_bilinear(image, uv), image.reshape(-1, 3), atol=1e-6)
    corner = sample_bilinear(image, np.array([[-0.3, 1.4], [0.5 / 7 + 0.5 / 7, 0.1]], np.float32))
    np.testing.assert_allclose(corner[0], image[4, 0], atol=1e-6)
    np.testing.assert_allclose(corner[1], 0.5 * (image[0, 0] + image[0, 1]), atol=1e-6)
