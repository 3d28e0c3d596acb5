"""Parallax occlusion mapping and bump mapping (strata.render.gpu.displacement_parallax) on a flat quad with an
analytic height field, on llvmpipe or a real GPU."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.camera import intrinsics, look_at
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import DisplacementMap, face_ranges
from strata.render.gpu import GpuRenderer
from strata.render.gpu.context import UnsupportedTechnique
from strata.render.gpu.displacement_parallax import GpuParallax, tangent_frame
from strata.render.scene import Material, Scene, SceneObject

pytestmark = pytest.mark.gpu

H = 0.08  # the plateau's height
SIZE = 256


@pytest.fixture(scope="module")
def pom():
    try:
        g = GpuParallax()
    except UnsupportedTechnique as exc:  # no GL 4.3 context on this machine
        pytest.skip(f"no OpenGL context: {exc}")
    yield g
    g.release()


def _quad_map() -> DisplacementMap:
    """A 2 × 1 quad in z = 0 (uv = (x / 2, y): T = (2, 0, 0), B = (0, 1, 0)), height H on the plateau
    u ∈ [0.3, 0.7], 0 around it and a pit of −1.5 H in one corner (so the march's range is ±1.5 H)."""
    p = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    n = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    base = TriangleMesh(p, np.array([[0, 1, 2], [0, 2, 3]], np.int32), uv, n)
    u = (np.arange(SIZE) + 0.5) / SIZE
    height = np.where((u >= 0.3) & (u <= 0.7), H, 0.0)[None, :].repeat(SIZE, 0)
    height[:16, :16] = -1.5 * H
    height = height.astype(np.float32)
    normals = np.zeros((SIZE, SIZE, 3), np.float32)
    normals[..., 2] = 1.0
    return DisplacementMap(base, height, normals, face_ranges(base, height))


def _camera():
    """Oblique: about 50° from the normal, looking along +x and a little +y."""
    return look_at([-0.4, 0.2, 1.3], [1.0, 0.5, 0.0], [0, 0, 1], intrinsics(220, 200, 150), 200, 150)


def test_tangent_frame_of_the_quad():
    t, b = tangent_frame(_quad_map().base)
    np.testing.assert_allclose(t, np.tile([2.0, 0, 0], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(b, np.tile([0, 1.0, 0], (4, 1)), atol=1e-6)


def test_bump_leaves_uv_unchanged(pom):
    dmap, cam = _quad_map(), _camera()
    bump = pom.render(dmap, cam, steps=0)
    hit = bump.mask
    assert hit.sum() > 5000
    # the uv is the base point's: the ray through the pixel meets z = 0 at (2u, v)
    ys, xs = np.nonzero(hit)
    d = (np.stack([xs, ys, np.ones_like(xs)], 1) @ np.linalg.inv(cam.K).T) @ cam.R  # world directions
    t = -cam.centre[2] / d[:, 2]
    base = cam.centre[:2] + t[:, None] * d[:, :2]
    np.testing.assert_allclose(bump.uv[hit], base * [0.5, 1.0], atol=2e-4)
    np.testing.assert_allclose(bump.depth[hit], t, rtol=1e-4)  # camera z per unit t
    assert np.all(bump.face[hit] >= 0) and np.all(bump.face[~hit] == -1)


def test_pom_offsets_uv_along_the_view_ray(pom):
    dmap, cam = _quad_map(), _camera()
    bump, par = pom.render(dmap, cam, steps=0), pom.render(dmap, cam, steps=32)
    np.testing.assert_array_equal(par.mask, bump.mask)
    np.testing.assert_array_equal(par.depth, bump.depth)  # POM does not move the geometry
    hit = par.mask
    base_uv = bump.uv[hit]
    base = np.concatenate([base_uv * [2.0, 1.0], np.zeros((len(base_uv), 1))], 1)  # the base points, world
    v = base - cam.centre  # view rays (toward the surface)
    shown = par.uv[hit]
    # a texel on the plateau (height H) is seen at the base point where the view ray crosses z = H, i.e.
    # displaced from it along the view direction's tangent component by H tan θ: (Δx, Δy) = −H v_xy / v_z
    expect = base_uv + H * v[:, :2] / v[:, 2:3] * [0.5, 1.0]
    on_top = (expect[:, 0] > 0.33) & (expect[:, 0] < 0.67) & (expect[:, 1] > 0.1)
    tan = np.linalg.norm(v[:, :2], axis=1) / -v[:, 2]
    assert on_top.sum() > 2000 and tan[on_top].min() > 0.7  # oblique: a shift of ≥ 0.7 H, many texels
    err = np.linalg.norm((shown - expect)[on_top] * [2.0, 1.0], axis=1)  # world units
    assert np.median(err) < 1e-3 * H and np.percentile(err, 99) < 0.02 * H
    # the shift really is H tan θ along the view's tangent direction
    shift = (base_uv - shown)[on_top] * [2.0, 1.0]
    np.testing.assert_allclose(np.linalg.norm(shift, axis=1), H * tan[on_top], rtol=0.02)
    along = np.sum(shift * v[on_top, :2], axis=1) / np.linalg.norm(shift, axis=1) / np.linalg.norm(v[on_top, :2],
                                                                                                   axis=1)
    assert along.min() > 0.999
    # ground well clear of the plateau (the rays never pass above it) stays where it is
    ground = (base_uv[:, 0] < 0.25) & (expect[:, 0] < 0.25) & (base_uv[:, 1] > 0.1)
    assert ground.sum() > 500
    np.testing.assert_allclose(shown[ground], base_uv[ground], atol=1e-4)
    # the plateau (seen shifted away from the camera by ≥ 0.55 H) hides the ground just behind its far edge,
    # and its near wall, facing the camera, shows: texels at u ≈ 0.3 cover far more pixels than on the base
    behind = (0.702, 0.72)
    assert ((base_uv[:, 0] > behind[0]) & (base_uv[:, 0] < behind[1])).sum() > 100
    assert ((shown[:, 0] > behind[0]) & (shown[:, 0] < behind[1])).sum() == 0
    wall = (0.29, 0.31)
    assert ((shown[:, 0] > wall[0]) & (shown[:, 0] < wall[1])).sum() > 2 * (
        (base_uv[:, 0] > wall[0]) & (base_uv[:, 0] < wall[1])).sum()


def test_pom_mask_is_the_base_raster_mask(pom):
    dmap, cam = _quad_map(), _camera()
    par = pom.render(dmap, cam, steps=16)
    gpu = GpuRenderer(pom.ctx)
    try:
        with pom.ctx:
            frame = gpu.render(Scene((SceneObject(dmap.base, material=Material()),)), cam, "single")
    finally:
        gpu.release()
    raster = frame.mask
    assert raster.sum() > 5000 and not raster.all()
    np.testing.assert_array_equal(par.mask, raster)
