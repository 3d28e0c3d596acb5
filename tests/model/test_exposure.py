"""Per-photo exposure and white balance: known gains come back from the texels several photos share."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.mesh import uv_sphere
from strata.model.exposure import corrected, estimate_exposure
from strata.model.texture_warp import warp_views
from strata.render.scene import Material, Scene, SceneObject
from strata.render.software import render

SIZE = (48, 96)
VIEWS = 10


@pytest.fixture(scope="module")
def shots():
    """A textured sphere seen from a ring of views: linear frames and masks (before any gain)."""
    mesh = uv_sphere(1.0, 24, 48)
    v, u = np.mgrid[0:SIZE[0], 0:SIZE[1]]
    texture = np.stack([0.45 + 0.3 * np.sin(u / 4.0), 0.4 + 0.3 * np.cos(v / 3.0), 0.25 + 0.2 * np.sin((u + v) / 6.0)],
                       -1).astype(np.float32)
    cameras = [look_at(3.5 * np.array([np.cos(a), np.sin(a), 0.3 * (-1) ** k]), [0, 0, 0], [0, 0, 1],
                       intrinsics(110, 112, 112), 112, 112, f"v{k}.png")
               for k, a in enumerate(np.linspace(0, 2 * np.pi, VIEWS, endpoint=False))]
    scene = Scene((SceneObject(mesh, material=Material((1, 1, 1), texture, ambient=1, diffuse=0)),))
    frames = [render(scene, c) for c in cameras]
    return mesh, cameras, [f.colour for f in frames], [f.mask for f in frames]


def _warp(shots, gains):
    mesh, cameras, linear, masks = shots
    photos = [linear_to_srgb8(np.clip(f * g, 0, 1)) for f, g in zip(linear, gains, strict=True)]
    return warp_views(lambda i: photos[i], masks, cameras, mesh, SIZE, texels_per_unit=12.0)


def test_known_gains_come_back_up_to_their_common_scale(shots):
    rng = np.random.default_rng(1)
    truth = np.exp(rng.normal(0, 0.15, (VIEWS, 3)))  # about ±15 % exposure, with white-balance drift
    exposure = estimate_exposure(_warp(shots, truth))
    relative = truth / np.exp(np.log(truth).mean(axis=0))  # the estimate's gauge: geometric mean 1 per channel
    np.testing.assert_allclose(np.exp(np.log(exposure.gains).mean(axis=0)), 1, atol=1e-5)
    np.testing.assert_allclose(exposure.gains, relative, rtol=0.02)
    assert exposure.pairs >= VIEWS and exposure.spread < 0.02  # every view linked to its neighbours


def test_equal_photos_get_unit_gains(shots):
    exposure = estimate_exposure(_warp(shots, np.ones((VIEWS, 3))))
    np.testing.assert_allclose(exposure.gains, 1, atol=0.01)


def test_a_highlight_in_one_photo_does_not_move_its_gain(shots):
    truth = np.ones((VIEWS, 3))
    truth[3] = [1.3, 1.2, 1.1]
    mesh, cameras, linear, masks = shots
    glare = [f.copy() for f in linear]
    glare[5][30:60, 30:60] = 1.0  # a burnt-out highlight covering a fifth of the object in view 5
    exposure = estimate_exposure(_warp((mesh, cameras, glare, masks), truth))
    relative = truth / np.exp(np.log(truth).mean(axis=0))
    np.testing.assert_allclose(exposure.gains, relative, rtol=0.02)


def test_corrected_views_agree_where_they_overlap(shots):
    rng = np.random.default_rng(2)
    views = _warp(shots, np.exp(rng.normal(0, 0.2, (VIEWS, 3))))
    fixed = corrected(views, estimate_exposure(views))

    def spread(v):  # per texel seen twice or more, the views' relative disagreement
        seen = v.weights > 0
        shared = seen.sum(axis=0) >= 2
        logs = np.where(seen[..., None], np.log(np.maximum(v.textures, 1e-3)), np.nan)[:, shared]
        return float(np.nanmean(np.nanstd(logs, axis=0)))

    assert spread(fixed) < 0.25 * spread(views)
    np.testing.assert_array_equal(fixed.weights, views.weights)
