"""Three-tier objects (thesis §6.2): a base, its displacement and a dynamic texture looked up at the hit: a plain +z
height field over the quad, and the projective relief ``strata relief build`` writes (a grid base whose normals
converge on the capture's camera)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from strata.core.camera import Camera, intrinsics
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.eval.relight import psnr, to_surface_frame
from strata.exchange.model_file import read_any_glb, write_displaced_glb
from strata.exchange.scene_file import load_scene
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import image_plane
from strata.model.relief import capture_view, height_field_displacement, projective_displacement
from strata.model.relightable import fit_relightable
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene, SceneObject, front_camera
from tests.fixtures.lit_captures import relief_capture

SIZE = 48
LIGHT = np.array([0.3, 0.4, 0.866])  # surface frame (the world of these scenes)


@pytest.fixture(scope="module")
def three_tier():
    photos, lights = relief_capture(count=16, size=SIZE)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    model = fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(6, 2, 2))).stored()
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    height = 0.08 * np.sin(9 * x) * np.cos(7 * y)  # the relief the photos show, in quad units
    return model, height_field_displacement(model.mesh, height)


@pytest.fixture(scope="module")
def projective(three_tier):
    """The same texture as a relief of ``strata relief build``: the height field raised along the pixels' rays of
    a capture camera (f = SIZE: its image plane one unit wide at D = 1) over a grid base of 3 × 3 cells, up to
    0.25 D (the UW buddha's range), the appearance on that base; its scene's world is the surface frame."""
    model, _ = three_tier
    plane = image_plane(Camera(intrinsics(float(SIZE), SIZE, SIZE), np.eye(3), np.zeros(3), SIZE, SIZE, "c.png"))
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    dmap = projective_displacement(plane, 0.125 * plane.depth * (1 + np.sin(9 * x) * np.cos(7 * y)), cell=16)
    assert len(dmap.base.faces) == 18
    return replace(model, mesh=dmap.base), dmap, plane


def _srgb(frame):
    return np.clip(frame.colour, 0, 1)


def _scene(model, dmap, light=LIGHT):
    return Scene((SceneObject.displaced(dmap, appearance=model),), (DirectionalLight(light / np.linalg.norm(light)),))


def _surface_scene(model):
    """The dynamic texture alone on the flat quad (no relief)."""
    return Scene((SceneObject.dynamic(model),), (DirectionalLight(LIGHT / np.linalg.norm(LIGHT)),))


def _grazing_camera():
    from strata.core.camera import intrinsics, look_at

    eye = np.array([0.0, -1.6, 0.45])
    return look_at(eye, np.zeros(3), np.array([0.0, 0.0, 1.0]), intrinsics(80.0, 96, 72), 96, 72)


@pytest.mark.parametrize("caster", ["software-tetra", pytest.param("tetra", marks=pytest.mark.gpu)])
def test_seen_head_on_a_three_tier_object_looks_like_its_dynamic_texture(three_tier, caster):
    model, dmap = three_tier
    camera = front_camera(model.texture.size)
    flat = FrameRenderer("software").render(_surface_scene(model), camera)
    renderer = FrameRenderer(caster)
    try:
        frame = renderer.render(_scene(model, dmap), camera)
    finally:
        renderer.release()
    mask = flat.mask & frame.mask
    assert mask.mean() > 0.97
    # the relief moves what each pixel sees a little (parallax of ≤ 0.08 seen from 4 units away)
    assert psnr(_srgb(frame) * 255, _srgb(flat) * 255, mask) > 30


@pytest.mark.gpu
def test_the_cpu_and_gpu_casters_draw_the_same_three_tier_picture(three_tier):
    model, dmap = three_tier
    frames = []
    for caster in ("software-tetra", "tetra"):
        renderer = FrameRenderer(caster)
        try:
            frames.append(renderer.render(_scene(model, dmap), _grazing_camera()))
        finally:
            renderer.release()
    both = frames[0].mask & frames[1].mask
    assert (frames[0].mask ^ frames[1].mask).sum() <= 0.01 * both.sum()
    assert psnr(_srgb(frames[0]) * 255, _srgb(frames[1]) * 255, both) >= 50


@pytest.mark.gpu
@pytest.mark.parametrize("view", ["capture", "grazing"])
def test_the_cpu_and_gpu_casters_draw_the_same_projective_relief(projective, view):
    """``tetra`` against ``software-tetra`` on the relief as ``strata relief build`` writes it, at the capture's
    own view (each ray near its texel's) and at a grazing one."""
    model, dmap, plane = projective
    camera = capture_view(plane) if view == "capture" else _grazing_camera()
    frames = []
    for caster in ("software-tetra", "tetra"):
        renderer = FrameRenderer(caster)
        try:
            frames.append(renderer.render(_scene(model, dmap), camera))
        finally:
            renderer.release()
    both = frames[0].mask & frames[1].mask
    assert both.mean() > (0.99 if view == "capture" else 0.05)  # measured: all of it, 8 %
    assert (frames[0].mask ^ frames[1].mask).sum() <= 0.01 * both.sum()
    value = psnr(_srgb(frames[0]) * 255, _srgb(frames[1]) * 255, both)
    print(f"projective relief, {view} view: tetra against software-tetra {value:.2f} dB")
    assert value >= 50


def test_planar_refuses_the_projective_relief_and_tetra_draws_it(projective):
    model, dmap, plane = projective
    scene = Scene((SceneObject.displaced(dmap, appearance=model, name="relief.glb"),), ())
    with pytest.raises(InputError, match=r"relief\.glb: base: --technique planar needs a model whose base is one"):
        FrameRenderer("planar").check(scene, "relief.glb")
    FrameRenderer("software-tetra").check(scene, "relief.glb")
    one_cell = projective_displacement(plane, np.full((12, 16), 0.1, np.float32))  # two triangles, but converging
    scene = Scene((SceneObject.displaced(one_cell, name="cell.glb"),), ())
    with pytest.raises(InputError, match="needs a base displaced along one normal"):
        FrameRenderer("planar").check(scene, "scene.json")


def test_at_a_grazing_view_the_relief_rises_above_the_base(three_tier):
    model, dmap = three_tier
    renderer = FrameRenderer("software-tetra")
    base = FrameRenderer("software").render(_surface_scene(model), _grazing_camera())
    relief = renderer.render(_scene(model, dmap), _grazing_camera())
    above = relief.mask & ~base.mask
    assert above.sum() > 20  # bumps stand out of the flat quad's silhouette
    relit = renderer.render(_scene(model, dmap, np.array([-0.5, 0.2, 0.84])), _grazing_camera())
    assert np.abs(relit.colour - relief.colour)[relief.mask].mean() > 0.01  # the appearance follows the light


def test_a_three_tier_file_reads_back_and_renders_through_the_scene_loader(three_tier, tmp_path):
    model, dmap = three_tier
    path = write_displaced_glb(tmp_path / "three.glb", dmap, model)
    stored = read_any_glb(path)
    assert stored.appearance is not None and stored.appearance.basis_counts == model.basis_counts
    scene = load_scene(path, LIGHT / np.linalg.norm(LIGHT))
    assert scene.objects[0].model is not None and scene.objects[0].displacement is not None
    renderer = FrameRenderer("software-tetra")
    frame = renderer.render(scene, front_camera(model.texture.size))
    direct = renderer.render(_scene(model, dmap), front_camera(model.texture.size))
    assert psnr(_srgb(frame) * 255, _srgb(direct) * 255, direct.mask) > 45  # 8-bit stored planes
