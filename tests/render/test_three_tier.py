"""Three-tier objects (thesis §6.2): a base, its displacement and a dynamic texture looked up at the hit."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.colour import srgb_to_linear
from strata.eval.relight import psnr, to_surface_frame
from strata.exchange.model_file import read_any_glb, write_displaced_glb
from strata.exchange.scene_file import load_scene
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relief import relief_displacement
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
    return model, relief_displacement(model.mesh, height)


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
