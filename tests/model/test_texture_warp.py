"""Occlusion-aware warping gives back a known texture, only where a view sees the surface."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.errors import InputError
from strata.core.mesh import quad, uv_sphere
from strata.model.texture_warp import fill_gutters, surface_map, warp_views
from strata.render.scene import Material, Scene, SceneObject
from strata.render.software import render

SIZE = (32, 64)


@pytest.fixture(scope="module")
def setup():
    mesh = uv_sphere(1.0, 24, 48)
    v, u = np.mgrid[0:SIZE[0], 0:SIZE[1]]
    texture = np.stack([0.5 + 0.4 * np.sin(u / 5.0), 0.5 + 0.4 * np.cos(v / 4.0), 0.3 + 0 * u], -1).astype(np.float32)
    cameras = [look_at(3.5 * np.array([np.cos(a), np.sin(a), 0.4]), [0, 0, 0], [0, 0, 1], intrinsics(90, 96, 96), 96,
                       96, f"v{k}.png") for k, a in enumerate(np.linspace(0, 2 * np.pi, 6, endpoint=False))]
    scene = Scene((SceneObject(mesh, material=Material((1, 1, 1), texture, ambient=1, diffuse=0)),))
    frames = [render(scene, c) for c in cameras]
    photos = [linear_to_srgb8(f.colour) for f in frames]
    return mesh, texture, cameras, photos, [f.mask for f in frames]


def test_warped_views_match_the_texture_where_seen(setup):
    mesh, texture, cameras, photos, masks = setup
    views = warp_views(lambda i: photos[i], masks, cameras, mesh, SIZE, texels_per_unit=10.0)
    seen = views.weights > 0
    assert 0.2 < seen.mean(axis=(1, 2)).min() and seen.mean(axis=(1, 2)).max() < 0.6  # about a hemisphere each
    error = np.abs(views.textures - texture)[seen]
    assert np.median(error) < 0.01 and np.percentile(error, 90) < 0.05
    np.testing.assert_allclose(np.linalg.norm(views.directions, axis=1), 1)


def test_texels_facing_away_get_no_weight(setup):
    mesh, _, cameras, photos, masks = setup
    views = warp_views(lambda i: photos[i], masks, cameras, mesh, SIZE, texels_per_unit=10.0)
    surface = surface_map(mesh, SIZE)
    for i, camera in enumerate(cameras):
        away = surface.face_normals @ camera.R[2] > 0.3  # normals along the viewing direction: the far side
        assert not views.weights[i].reshape(-1)[surface.texel[away]].any()


def test_a_view_that_sees_none_of_the_mesh(setup):
    mesh, _, cameras, photos, masks = setup
    away = look_at([0, 0, 5], [0, 0, 10], [0, 1, 0], intrinsics(90, 96, 96), 96, 96, "away.png")
    with pytest.raises(InputError, match=r"away\.png: visibility: this view sees none of the mesh"):
        warp_views(lambda i: photos[i], masks, [*cameras[:2], away], mesh, SIZE, 10.0)


def test_gutters_take_the_nearest_valid_texel():
    image = np.zeros((4, 5, 1), np.float32)
    image[1, 1], image[2, 3] = 1, 2
    valid = image[..., 0] > 0
    filled = fill_gutters(image, valid)[..., 0]
    assert filled[0, 0] == 1 and filled[3, 4] == 2 and filled[1, 1] == 1 and filled[2, 3] == 2
    assert srgb_to_linear(0.0) == 0  # (the module's sampling runs in linear light)


@pytest.mark.parametrize("distance", [4.0, 8.0])
def test_coverage_counts_the_photo_pixels_the_texels_cover(distance):
    # a 2×2 quad facing a camera on its axis, 32² texels over it (16 texels a unit): summed over the texels, the
    # coverage is the quad's area in the photo, (f·2/z)² pixels, less the eroded rim of the silhouette
    mesh = quad(2.0, 2.0)
    camera = look_at([0, 0, distance], [0, 0, 0], [0, 1, 0], intrinsics(200, 160, 160), 160, 160, "front.png")
    frame = render(Scene((SceneObject(mesh, material=Material((0.5, 0.5, 0.5), ambient=1, diffuse=0)),)), camera)
    views = warp_views(lambda _: linear_to_srgb8(frame.colour), [frame.mask], [camera], mesh, (32, 32), 16.0)
    f = camera.K[0, 0]
    expected = (f * 2.0 / distance) ** 2
    assert views.coverage.shape == (32, 32)
    assert 0.8 * expected < views.coverage.sum() <= 1.01 * expected  # measured 0.98 and 0.87 of it (the erosion)
    seen = views.weights[0] > 0
    # nearly uniform over a facing quad: the footprint takes cos θ of the ray for the foreshortening, which a
    # fronto-parallel plane does not have (0.94 at the corners here)
    np.testing.assert_allclose(views.coverage[seen], expected / 32 ** 2, rtol=0.08)


def test_the_nearest_seen_texel_is_exact_near_the_seen_region_and_close_far_from_it(monkeypatch):
    from scipy.spatial import cKDTree

    from strata.model import texture_warp

    rng = np.random.default_rng(0)
    points = rng.normal(size=(40_000, 3))
    points /= np.linalg.norm(points, axis=1, keepdims=True)  # a sphere, seen above z = −0.5: a large unseen cap
    seen = points[:, 2] > -0.5

    class Surface:
        texel = np.arange(len(points))

        def points_of(self, select):
            return points[select]

    spacing = np.sqrt(4 * np.pi / len(points))
    exact = texture_warp.nearest_seen(seen, Surface(), len(points), spacing)  # 34k seen ≤ NEAREST_POINTS: exact
    d_exact, _ = cKDTree(points[seen]).query(points[~seen])
    assert np.allclose(np.linalg.norm(points[exact[~seen]] - points[~seen], axis=1), d_exact)
    monkeypatch.setattr(texture_warp, "NEAREST_POINTS", 1000)
    monkeypatch.setattr(texture_warp, "FAR_POINTS", 500)
    near = texture_warp.nearest_seen(seen, Surface(), len(points), spacing)
    d = np.linalg.norm(points[near[~seen]] - points[~seen], axis=1)
    step = -(-int(seen.sum()) // 500)
    radius = 2 * np.sqrt(step) * spacing
    within = d_exact < radius
    assert within.any() and (~within).any()
    assert np.allclose(d[within], d_exact[within])  # exact within r of the seen region
    assert (d[~within] <= d_exact[~within] + radius).all()  # beyond it, a subsample point at most ~r farther
    assert (near[seen] == -1).all() and seen[near[~seen]].all()


def test_a_view_warped_in_chunks_from_the_compact_map_is_the_view_warped_whole(setup):
    from strata.model.texture_warp import texel_faces, warp_view

    mesh, _, cameras, photos, masks = setup
    whole = warp_view(photos[0], masks[0], cameras[0], mesh, surface_map(mesh, SIZE), 10.0)
    compact = texel_faces(mesh, SIZE)
    for got, want in zip(warp_view(photos[0], masks[0], cameras[0], mesh, compact, 10.0, chunk=37), whole,
                         strict=True):
        np.testing.assert_array_equal(got, want)  # each texel on its own: no chunk changes a bit
