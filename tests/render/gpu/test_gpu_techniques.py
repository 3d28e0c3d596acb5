"""GPU renderer (llvmpipe in CI): every technique and granularity against the CPU reference, limits, caching."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.gpu_scenes import (
    Case,
    agreement,
    buddha_case,
    cases,
    mixed_scene,
    near_camera,
    tall_model,
    view_dependent_model,
    wide_model,
)

from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.render import software
from strata.render.frame import Frame
from strata.render.gpu import TECHNIQUES, GpuRenderer, UnsupportedTechnique, packed
from strata.render.scene import Material, Scene, SceneObject, single_model_scene

pytestmark = pytest.mark.gpu

SUPPORTED = {"blend": ("object",), "packed": ("object", "vertex"), "single": ("object", "vertex", "pixel")}
SYNTHETIC = ("relief, front camera", "relief, oblique camera", "view sphere, near camera", "mixed scene")
COMBOS = [(t, g) for t in TECHNIQUES for g in SUPPORTED[t]]
# The contract is 40 dB; on llvmpipe every case holds ≥ 57 dB (the packed technique's filtered 8-bit codes are
# the weakest), so 50 dB also catches small systematic offsets, such as one code step in the 8-bit unpacking.
MIN_PSNR = 50.0


@pytest.fixture(scope="module")
def renderer():
    r = GpuRenderer()
    yield r
    r.release()


@pytest.fixture(scope="module")
def synthetic() -> dict[str, Case]:
    return cases()


@pytest.fixture(scope="module")
def references():
    """CPU frames per (case, granularity), rendered once."""
    store: dict[tuple[str, str], Frame] = {}

    def get(case: Case, granularity: str) -> Frame:
        key = (case.name, granularity)
        if key not in store:
            store[key] = software.render(case.scene, case.camera, granularity)
        return store[key]

    return get


def check_agreement(renderer, references, case, technique, granularity):
    frame = renderer.render(case.scene, case.camera, technique, granularity)
    assert renderer.ctx.error == "GL_NO_ERROR"
    ref = references(case, granularity)
    a = agreement(frame, ref)
    assert frame.colour.shape == ref.colour.shape and frame.colour.dtype == np.float32
    assert ref.mask.mean() > 0.2  # the object fills a good part of the image
    assert a.psnr >= MIN_PSNR, a
    assert a.depth_error < 1e-4, a
    assert a.mask_agreement >= 0.995, a
    bg = np.asarray(case.scene.background, np.float32)
    assert np.all(frame.colour[~frame.mask] == bg) and np.all(np.isinf(frame.depth[~frame.mask]))


@pytest.mark.parametrize("name", SYNTHETIC)
@pytest.mark.parametrize(("technique", "granularity"), COMBOS)
def test_gpu_agrees_with_software(renderer, synthetic, references, name, technique, granularity):
    check_agreement(renderer, references, synthetic[name], technique, granularity)


@pytest.fixture(scope="module")
def buddha(uw_dir) -> Case:
    return buddha_case(uw_dir / "buddha")


@pytest.mark.parametrize(("technique", "granularity"), COMBOS)
def test_gpu_agrees_with_software_on_the_buddha(renderer, buddha, references, technique, granularity):
    check_agreement(renderer, references, buddha, technique, granularity)


def test_each_granularity_matches_its_own_reference_best(renderer, synthetic, references):
    """The near camera makes the three granularities differ, so a mixed-up granularity would show."""
    case = synthetic["view sphere, near camera"]
    for technique, granularity in COMBOS:
        frame = renderer.render(case.scene, case.camera, technique, granularity)
        scores = {g: agreement(frame, references(case, g)).psnr for g in ("object", "vertex", "pixel")}
        assert max(scores, key=scores.get) == granularity, (technique, granularity, scores)


def test_packed_in_several_passes_agrees(renderer, synthetic, references):
    """Two texture units per pass: the 6/2/2 model's four RGBA8 textures take two additive passes."""
    few = GpuRenderer(renderer.ctx, max_texture_units=2)
    try:
        case = synthetic["mixed scene"]
        model = case.scene.objects[0].model
        for granularity in ("object", "vertex"):
            assert packed.passes(few.limits, model, granularity) == 2
            assert packed.passes(renderer.limits, model, granularity) == 1
            a = agreement(few.render(case.scene, case.camera, "packed", granularity), references(case, granularity))
            assert a.psnr >= MIN_PSNR and a.mask_agreement >= 0.995, a
    finally:
        few.release()
    assert renderer.ctx.error == "GL_NO_ERROR"


def test_draw_writes_srgb_with_row_0_at_the_top(renderer, synthetic):
    case = synthetic["mixed scene"]
    cam = case.camera
    tex = renderer.ctx.texture((cam.width, cam.height), 4)
    fbo = renderer.ctx.framebuffer([tex])
    try:
        renderer.draw(case.scene, cam, "single", "pixel", fbo)
        assert renderer.ctx.error == "GL_NO_ERROR"
        window = np.frombuffer(fbo.read(components=3), np.uint8).reshape(cam.height, cam.width, 3)
        image = window[::-1]  # GL row 0 is the window's bottom
        expected = linear_to_srgb8(renderer.render(case.scene, cam, "single", "pixel").colour)
        assert np.abs(image.astype(int) - expected).max() <= 1
        assert np.abs(window.astype(int) - expected).max() > 10  # not symmetric: the flip is what matches
    finally:
        fbo.release()
        tex.release()


def test_vertex_single_beyond_the_output_limit_is_unsupported(renderer):
    limit = renderer.limits.max_vertex_output_components
    scene = single_model_scene(tall_model(limit), np.array([0.0, 0.0, 1.0]))
    renderer.supports(scene, "single", "object")  # per object and per pixel need no varyings
    renderer.supports(scene, "single", "pixel")
    with pytest.raises(UnsupportedTechnique, match="GL_MAX_VERTEX_OUTPUT_COMPONENTS") as err:
        renderer.supports(scene, "single", "vertex")
    assert str(limit) in err.value.message
    small = single_model_scene(tall_model(8), np.array([0.0, 0.0, 1.0]))
    renderer.supports(small, "single", "vertex")


def test_blend_does_object_granularity_only(renderer, synthetic):
    case = synthetic["view sphere, near camera"]
    for granularity in ("vertex", "pixel"):
        with pytest.raises(InputError, match="blend") as err:
            renderer.render(case.scene, case.camera, "blend", granularity)
        assert not isinstance(err.value, UnsupportedTechnique)
    with pytest.raises(InputError, match="technique"):
        renderer.supports(case.scene, "raytrace", "object")


def test_texture_wider_than_the_limit_is_unsupported(renderer):
    limit = renderer.limits.max_texture_size
    scene = single_model_scene(wide_model(limit + 1), np.array([0.0, 0.0, 1.0]))
    for technique in TECHNIQUES:
        with pytest.raises(UnsupportedTechnique, match="GL_MAX_TEXTURE_SIZE"):
            renderer.supports(scene, technique, "object")
    renderer.supports(single_model_scene(wide_model(limit), np.array([0.0, 0.0, 1.0])), "single", "object")
    sphere = view_dependent_model()
    wide = Material(texture=np.zeros((1, limit + 1, 3), np.float32))
    scene = Scene((SceneObject.dynamic(sphere), SceneObject(sphere.mesh, np.eye(4), wide)))
    with pytest.raises(UnsupportedTechnique, match="GL_MAX_TEXTURE_SIZE"):
        renderer.supports(scene, "packed", "object")


@pytest.mark.parametrize(("technique", "granularity"), COMBOS)
def test_rendering_again_uploads_nothing(technique, granularity):
    r = GpuRenderer()
    try:
        model = view_dependent_model()
        scene, cam = mixed_scene(model), near_camera()
        first = r.render(scene, cam, technique, granularity)
        made = r.cache.created
        assert made > 0
        again = r.render(scene, cam, technique, granularity)
        assert r.cache.created == made
        assert np.array_equal(first.colour, again.colour)
        r.render(mixed_scene(view_dependent_model(seed=2)), cam, technique, granularity)  # a new model: uploads
        assert r.cache.created > made
    finally:
        r.release()
