"""Scenes of many models (thesis §6.1.2): 100 instances of one dynamic-textured model drawn in one instanced call
match 100 separately drawn objects (one draw call and uniform set each), and share one upload of the model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fixtures.gpu_scenes import agreement, view_dependent_model
from scipy.spatial.transform import Rotation

from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.mesh import uv_sphere
from strata.eval.relight import psnr
from strata.model.dynamic_model import DynamicModel
from strata.render import software
from strata.render.gpu import GpuRenderer
from strata.render.gpu.base import View
from strata.render.gpu.renderer import instance_groups
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject

pytestmark = pytest.mark.gpu
MIN_PSNR = 50.0
PLAIN = uv_sphere(0.8)  # one mesh object for every scene: the renderer caches buffers per mesh
CAMERA = look_at([1.0, -6.0, 9.0], [0, 0, 0], [0, 1, 0], intrinsics(130, 160, 120), 160, 120)


def crowd(model: DynamicModel, count: int = 100, other: DynamicModel | None = None) -> Scene:
    """``count`` instances on a 10-wide grid, each turned and scaled differently (so each sees the camera and
    light from its own direction), overlapping their neighbours; every 7th is ``other``'s when given, and a
    plain sphere stands among them (ordinary objects are drawn by their own program)."""
    rng = np.random.default_rng(3)
    objects = []
    for i in range(count):
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix() * rng.uniform(0.45, 0.7)
        m[:3, 3] = (i % 10 - 4.5, i // 10 - 4.5, rng.uniform(-0.5, 0.5))
        objects.append(SceneObject.dynamic(other if other is not None and i % 7 == 3 else model, m))
    objects.append(SceneObject(PLAIN, material=Material(colour=(0.7, 0.3, 0.2))))
    return Scene(tuple(objects), (DirectionalLight(np.array([0.3, -0.4, 0.87]) / np.linalg.norm([0.3, -0.4, 0.87])),))


@pytest.fixture(scope="module")
def models() -> tuple[DynamicModel, DynamicModel]:
    return view_dependent_model(), view_dependent_model(basis=(3, 1, 1), seed=5)


@pytest.mark.parametrize("granularity", ["object", "vertex", "pixel"])
def test_100_instances_draw_the_pixels_of_100_separate_objects(models, granularity):
    scene = crowd(models[0], 100, models[1])
    assert [len(g) for g in instance_groups(scene)] == [86, 14]  # two models, the plain sphere in neither
    instanced, separate = GpuRenderer(), GpuRenderer(instancing=False)
    try:
        a = instanced.render(scene, CAMERA, "single", granularity)
        b = separate.render(scene, CAMERA, "single", granularity)
        assert instanced.ctx.error == "GL_NO_ERROR"
        match = agreement(a, b)
        assert a.mask.mean() > 0.3  # the crowd fills the view
        assert match.psnr >= MIN_PSNR and match.mask_agreement == 1.0 and match.depth_error < 1e-5, match
    finally:
        instanced.release()
        separate.release()


def test_instances_agree_with_the_cpu_reference(models):
    """The instanced path against the CPU renderer (the contract every technique keeps), pixel granularity."""
    scene = crowd(models[0], 30)
    gpu = GpuRenderer()
    try:
        match = agreement(gpu.render(scene, CAMERA, "single", "pixel"), software.render(scene, CAMERA, "pixel"))
    finally:
        gpu.release()
    assert match.psnr >= 40.0 and match.mask_agreement > 0.995, match


def test_one_model_is_uploaded_once_for_all_its_instances(models):
    gpu = GpuRenderer()
    try:
        gpu.render(crowd(models[0], 1), CAMERA, "single", "pixel")
        one = gpu.cache.created
        # + its instance buffer and vertex array, and the deferred resolve's (empty) vertex array
        gpu.render(crowd(models[0], 100), CAMERA, "single", "pixel")
        assert gpu.cache.created - one == 3
        gpu.render(crowd(models[0], 100), CAMERA, "single", "pixel")  # new objects, the same model: nothing new
        assert gpu.cache.created - one == 3
    finally:
        gpu.release()


def test_small_objects_draw_a_coarser_level_that_looks_the_same(models):
    """With a tolerance of a pixel, instances a few pixels across are drawn with a coarser level of their mesh
    (fewer triangles), and the frame keeps the full mesh's look: the silhouettes and colours move by less than
    that pixel."""
    model = replace(models[0], mesh=uv_sphere(0.8, 32, 64))  # the same lat-long atlas, finer than the fixture's
    scene = crowd(model, 100)
    full, coarse = GpuRenderer(), GpuRenderer(detail=1.0)
    try:
        view = View(scene, CAMERA, np.eye(4))
        groups = instance_groups(scene)
        split = coarse.by_level_of_detail(view, groups[0])
        drawn = sum(len(members) * len((m if m is not None else model.mesh).faces) for m, members in split)
        assert drawn <= 0.5 * len(groups[0]) * len(model.mesh.faces)  # at most half the triangles
        a = coarse.render(scene, CAMERA, "single", "pixel")
        b = full.render(scene, CAMERA, "single", "pixel")
        match = agreement(a, b)
        both = a.mask & b.mask
        inside = psnr(linear_to_srgb8(a.colour), linear_to_srgb8(b.colour), both)
        print(f"LOD against the full mesh: {match}, {inside:.1f} dB where both drew")
        assert match.mask_agreement >= 0.99 and match.psnr >= 28.0 and inside >= 35.0, (match, inside)
        coarse.detail = 1e-9  # a tolerance no coarser level meets
        assert [mesh for mesh, _ in coarse.by_level_of_detail(view, groups[0])] == [None]
    finally:
        full.release()
        coarse.release()


def test_a_tolerance_that_is_not_a_positive_number_is_refused():
    with pytest.raises(InputError, match="detail"):
        GpuRenderer(detail=-1.0)
