"""The one front (strata.render.frame_renderer): every registered technique draws any scene, and displaced
objects meet the other objects by depth (a displaced sphere half sunk in a wall)."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.displacement_maps import RADIUS, sphere_map

from strata.core.camera import intrinsics, look_at
from strata.core.mesh import quad
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject
from strata.render.techniques import REGISTRY, names, technique

pytestmark = pytest.mark.gpu  # GPU techniques among those drawn
SHIFT, SCALE = np.array([0.3, -0.2, 0.1]), 1.5


@pytest.fixture(scope="module")
def displaced_sphere():
    return sphere_map(2, 128)


def _transform() -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = SCALE * np.eye(3)
    m[:3, 3] = SHIFT
    return m


def _wall() -> SceneObject:
    """A plane facing the camera (+z) one unit in front of the sphere's centre: the sphere's cap (radius 1.65)
    pokes through it, its rim is hidden behind it."""
    mesh = quad(5.0, 5.0)
    m = np.eye(4)
    m[:3, 3] = SHIFT + np.array([0.0, 0.0, 1.0])
    return SceneObject(mesh, m, Material(colour=(0.2, 0.6, 0.9)), name="wall")


def _camera():
    return look_at(SHIFT + np.array([0.4, 0.3, 6.0]), SHIFT, [0, 1, 0], intrinsics(70, 96, 72), 96, 72)


def _scene(*objects: SceneObject) -> Scene:
    return Scene(objects, (DirectionalLight(np.array([0.0, 0.0, 1.0])),))


def _analytic_depth(camera) -> np.ndarray:
    """Camera z of the sphere of radius SCALE·RADIUS at SHIFT (+∞ off it)."""
    uv = np.stack(np.meshgrid(np.arange(camera.width), np.arange(camera.height)), -1).reshape(-1, 2)
    origin, dirs = camera.pixel_to_ray(uv.astype(np.float64))
    oc, r = origin - SHIFT, SCALE * RADIUS
    b = dirs @ oc
    disc = b * b - (oc @ oc - r * r)
    t = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    z = (camera.R[2] @ dirs.T) * t
    return z.reshape(camera.height, camera.width)


def test_registry_lists_each_kind_with_a_partner_of_the_other():
    assert set(names("surface")) >= {"software", "blend", "packed", "single", "raster"}
    assert set(names("displacement")) == {"tetra", "planar", "pom", "bump", "software-tetra"}
    for entry in REGISTRY.values():
        partner = technique(entry.partner)
        assert partner.kind != entry.kind or entry.name == "raster"
        assert entry.kind == "surface" or entry.caster
    with pytest.raises(Exception, match="expected one of"):
        technique("nonesuch")


@pytest.mark.parametrize("name", ["software-tetra", "tetra"])
def test_a_transformed_displaced_sphere_has_its_true_depth(displaced_sphere, name):
    camera = _camera()
    renderer = FrameRenderer(name)
    frame = renderer.render(_scene(SceneObject.displaced(displaced_sphere, _transform())), camera)
    renderer.release()
    truth = _analytic_depth(camera)
    both = frame.mask & np.isfinite(truth)
    assert (frame.mask ^ np.isfinite(truth)).sum() <= 0.03 * np.isfinite(truth).sum()  # measured 6 of 1256 pixels
    error = np.abs(frame.depth[both] - truth[both]) / (SCALE * RADIUS)
    assert np.percentile(error, 95) < 0.01 and error.max() < 0.05  # measured 0.0029 and 0.025 (both casters)


@pytest.mark.parametrize("name", ["software", "software-tetra", "single", "tetra"])
def test_displaced_and_surface_objects_meet_by_depth(displaced_sphere, name):
    camera = _camera()
    renderer = FrameRenderer(name)
    sphere = SceneObject.displaced(displaced_sphere, _transform())
    together = renderer.render(_scene(sphere, _wall()), camera)
    alone = renderer.render(_scene(sphere), camera)
    wall = renderer.render(_scene(_wall()), camera)
    renderer.release()
    nearer = np.minimum(alone.depth, wall.depth)
    np.testing.assert_allclose(together.depth, nearer, rtol=1e-5)
    in_front = alone.depth < wall.depth
    assert in_front.mean() > 0.05 and (alone.mask & ~in_front).sum() > 100  # the cap in front, the rim hidden
    np.testing.assert_allclose(together.colour[in_front], alone.colour[in_front], atol=1e-6)
    np.testing.assert_allclose(together.colour[~in_front & wall.mask], wall.colour[~in_front & wall.mask],
                               atol=1e-6)


def test_cpu_and_gpu_fronts_agree_on_a_mixed_scene(displaced_sphere):
    camera = _camera()
    scene = _scene(SceneObject.displaced(displaced_sphere, _transform()), _wall())
    frames = {}
    for name in ("software", "single"):
        renderer = FrameRenderer(name)
        frames[name] = renderer.render(scene, camera)
        renderer.release()
    cpu, gpu = frames["software"], frames["single"]
    same = (cpu.mask == gpu.mask).mean()
    assert same > 0.995
    both = cpu.mask & gpu.mask
    assert np.median(np.abs(cpu.colour[both] - gpu.colour[both])) < 1e-3


def test_raster_draws_a_displaced_object_as_its_base(displaced_sphere):
    camera = _camera()
    renderer = FrameRenderer("raster")
    frame = renderer.render(_scene(SceneObject.displaced(displaced_sphere, _transform())), camera)
    renderer.release()
    truth = _analytic_depth(camera)
    hit = frame.mask & np.isfinite(truth)
    assert (frame.depth[hit] > truth[hit] + 0.01).mean() > 0.9  # the unit base lies inside the 1.1 surface
