"""Plane sweep inside the hull: depth maps of a textured sphere seen through a too-large hull land on the sphere;
windows tilted to a surface's normals match better than fronto-parallel ones; a later round searches from a
refined surface; a textureless one gets no depths; bad settings are refused."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh, uv_sphere
from strata.core.rasterize import rasterize
from strata.model.plane_sweep import SweepConfig, neighbour_views, prepare, scaled_camera, surface_normals, sweep_depths
from strata.synthetic.textured_object import ring_cameras, sdf_mesh, textured_views

RADIUS = 0.6


def _sphere_sdf(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p, axis=1) - RADIUS


def _world_points(depth_map) -> np.ndarray:
    v, u = np.nonzero(depth_map.valid)
    cam = depth_map.camera
    rays = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64) @ np.linalg.inv(cam.K).T
    return (rays * depth_map.depth[v, u, None] - cam.t) @ cam.R


@pytest.fixture(scope="module")
def sphere_views():
    truth = sdf_mesh(_sphere_sdf, [-0.7] * 3, [0.7] * 3, 64)
    cameras = ring_cameras(8, (96, 96), (25.0, -15.0), distance=3.0)
    return cameras, textured_views(truth, cameras, feature=0.05)


def test_sweep_recovers_the_sphere_behind_a_larger_hull(sphere_views):
    cameras, images = sphere_views
    hull = uv_sphere(0.7, 24, 48)  # 0.1 outside the surface everywhere
    config = SweepConfig(depth=0.15, steps=32, window=5, neighbours=4, scale=1.0)
    maps, inputs = sweep_depths(cameras, lambda i: images[i][..., :3], hull, config)
    errors, covered = [], []
    for m, hull_depth in zip(maps, inputs.hull_depth, strict=True):
        errors.append(np.abs(_sphere_sdf(_world_points(m))))
        on_object = np.isfinite(hull_depth) & np.isfinite(m.score)
        covered.append(m.valid.sum() / max(on_object.sum(), 1))
    error = np.concatenate(errors)
    pixel = 3.0 / cameras[0].K[0, 0]  # one pixel at the object's distance
    assert np.mean(covered) > 0.35
    assert np.median(error) < 0.5 * pixel  # the hull is 0.1 ≈ 4 pixels off
    assert np.mean(error < 2 * pixel) > 0.85  # the rest, mostly at grazing limbs, is for fusion to vote out


def test_surface_normals_of_a_sphere_depth_map(sphere_views):
    cameras, _ = sphere_views
    cam = cameras[0]
    sphere = uv_sphere(RADIUS, 48, 96)
    depth = rasterize(sphere.positions, sphere.faces, cam).depth
    n = surface_normals(depth, cam)
    v, u = np.nonzero(np.isfinite(depth))
    X = (np.stack([u, v, np.ones_like(u)], 1) @ np.linalg.inv(cam.K).T) * depth[v, u, None]
    truth = (X - cam.R @ np.zeros(3) - cam.t)  # camera-frame point minus the camera-frame centre (world origin)
    truth /= np.linalg.norm(truth, axis=1, keepdims=True)
    tilted = n[v, u, 2] < 0.999999  # fronto-parallel where the normal is unreliable (edges) or too grazing
    cos = np.abs(np.sum(n[v, u][tilted] * truth[tilted], axis=1))
    assert tilted.mean() > 0.6
    assert np.degrees(np.arccos(np.clip(np.median(cos), -1, 1))) < 2.0


def test_slanted_windows_on_the_surface_match_better_than_fronto_parallel(sphere_views):
    # A later round searches from a refined surface (here a sphere 0.01 outside the true one) with windows on its
    # tangent planes: fronto-parallel 9 × 9 windows are sheared in the neighbours and score lower at the true
    # depth.
    cameras, images = sphere_views
    hull = uv_sphere(0.7, 24, 48)
    sphere = uv_sphere(RADIUS + 0.01, 48, 96)
    base = SweepConfig(depth=0.05, steps=24, window=9, neighbours=2, scale=1.0, min_score=0.0, min_uniqueness=0.0)
    inputs = prepare(cameras, lambda i: images[i][..., :3], hull, base)
    surface = [rasterize(sphere.positions, sphere.faces, c).depth for c in inputs.cameras]
    result = {}
    for slanted in (False, True):
        config = SweepConfig(**{**base.__dict__, "slanted": slanted})
        maps, _ = sweep_depths(cameras, None, hull, config, None, inputs, surface, 0.05)
        error = np.concatenate([np.abs(_sphere_sdf(_world_points(m))) for m in maps])
        score = np.concatenate([m.score[m.valid] for m in maps])
        result[slanted] = (np.median(error), np.median(score))
    assert result[True][1] > result[False][1] + 0.05  # median ZNCC 0.39 → 0.51 when written
    assert result[True][0] < 0.85 * result[False][0]  # median error 0.0088 → 0.0067


def test_textureless_photos_give_no_depth(sphere_views):
    cameras, images = sphere_views
    grey = np.full_like(images[0][..., :3], 128)  # the background too: no window anywhere has contrast
    maps, _ = sweep_depths(cameras[:4], lambda i: grey, uv_sphere(0.7, 16, 32),
                           SweepConfig(steps=8, window=5, neighbours=2, scale=1.0))
    assert not any(m.valid.any() for m in maps)


def test_scaled_camera_keeps_pixel_centres():
    cam = ring_cameras(1, (101, 60))[0]
    half, w, h = scaled_camera(cam, 0.5)
    assert (w, h) == (50, 30)
    X = np.array([[0.1, -0.2, 0.3]])
    uv, _ = cam.project(X)
    uv2, _ = half.project(X)
    assert np.allclose(uv2, (uv + 0.5) * [50 / 101, 30 / 60] - 0.5)


def test_large_photos_match_at_most_max_side_pixels_across(sphere_views):
    cameras, images = sphere_views
    hull = uv_sphere(0.7, 12, 24)
    photos = lambda i: images[i][..., :3]  # noqa: E731
    capped = prepare(cameras[:2], photos, hull, SweepConfig(scale=1.0, max_side=48))
    assert [g.shape for g in capped.grey] == [(48, 48)] * 2 and capped.cameras[0].width == 48
    assert capped.hull_depth[0].shape == (48, 48)
    assert prepare(cameras[:2], photos, hull, SweepConfig(scale=0.5, max_side=800)).grey[0].shape == (48, 48)


def test_neighbours_are_the_nearest_directions_but_not_the_view_itself():
    cameras = ring_cameras(12, (32, 32), (20.0,))
    n = neighbour_views(cameras, np.zeros(3), 2, 1.0)
    assert sorted(n[0]) == [1, 11]
    assert not np.any(n == np.arange(12)[:, None])


@pytest.mark.parametrize("change", [{"window": 4}, {"window": 1}, {"steps": 2}, {"neighbours": 0},
                                    {"best": 3, "neighbours": 2}, {"scale": 0.0}, {"max_side": 8}, {"depth": -0.1},
                                    {"min_score": float("nan")}])
def test_bad_settings_are_refused(change):
    with pytest.raises(InputError):
        SweepConfig(**change).checked()


def test_bad_inputs_are_refused(sphere_views):
    cameras, images = sphere_views
    hull = uv_sphere(0.7, 8, 16)
    with pytest.raises(InputError, match="at least 2 views"):
        prepare(cameras[:1], lambda i: images[i][..., :3], hull, SweepConfig())
    with pytest.raises(InputError, match="camera says"):
        prepare(cameras[:2], lambda i: images[i][:50, :, :3], hull, SweepConfig())
    with pytest.raises(InputError, match="colour image"):
        prepare(cameras[:2], lambda i: images[i][..., 0], hull, SweepConfig())
    with pytest.raises(InputError, match="no faces"):
        prepare(cameras[:2], lambda i: images[i][..., :3], TriangleMesh(hull.positions, hull.faces[:0]),
                SweepConfig())
