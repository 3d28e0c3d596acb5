"""The capture chain's defaults: a basis that fits the number of views; the meso tier from the photos' own
surface."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.profile import StageLog
from strata.model import texture_warp
from strata.model.capture_model import (
    CHROMA_FLOOR,
    LARGEST_BASIS,
    CaptureConfig,
    basis_for,
    build_capture_model,
    capture_surfaces,
    chroma_factor_for,
    fitting_of,
)
from strata.model.displacement_bake import displaced_surface, surface_distance
from strata.synthetic.turntable import object_sdf as turntable_sdf
from strata.synthetic.turntable import render_view, turntable_cameras


@pytest.mark.parametrize("views", range(1, 41))
def test_the_default_basis_never_asks_for_more_images_than_the_views_span(views):
    y, u, v = basis_for(views)
    assert max(y, u, v) <= max(views - 1, 0)  # m photos minus their mean span at most m − 1 directions
    assert u == v and u <= y and (u >= 1 or y == 0)  # chroma gets at least one image once luma has any
    assert 2 * u >= y > 2 * (u - 1) or u == LARGEST_BASIS[1]  # the 2 : 1 split of 4/2/2, 8/4/4, 16/8/8
    if views > LARGEST_BASIS[0]:
        assert (y, u, v) == LARGEST_BASIS
    else:
        assert y == views - 1  # with few views every direction they span is kept


def test_the_default_sizes_are_fixed_points():
    for basis in ((4, 2, 2), (8, 4, 4), (16, 8, 8)):
        assert basis_for(basis[0] + 1, basis) == basis
        assert basis_for(100, basis) == basis


def test_only_the_automatic_basis_drops_chroma_that_does_not_vary():
    automatic = fitting_of(CaptureConfig(), 12, (512, 512))
    assert automatic.basis == basis_for(12) and automatic.chroma_floor == CHROMA_FLOOR > 0
    asked = fitting_of(CaptureConfig(basis=(6, 3, 3)), 12, (512, 512))
    assert asked.basis == (6, 3, 3) and asked.chroma_floor == 0  # a basis the user asked for is what they get


@pytest.fixture(scope="module")
def turntable():
    cameras = turntable_cameras(24, (120, 90))
    images = [render_view(c) for c in cameras]
    return cameras, images, [im[..., 3] >= 128 for im in images]


def test_the_meso_tier_puts_the_full_surface_back_on_a_coarse_base(turntable):
    cameras, images, masks = turntable
    config = CaptureConfig(resolution=96, faces=300, texture=128, memory=None, meso=True)
    result = build_capture_model(lambda i: images[i][..., :3], masks, cameras, config)
    dmap = result.displacement
    assert "bake" in result.log.stages and dmap.hit_fraction > 0.95
    # one atlas: the dynamic texture is over the displacement's base, texel for texel
    assert np.array_equal(result.model.mesh.faces, dmap.base.faces) and dmap.size == result.atlas.size
    assert np.allclose(result.model.mesh.uvs, dmap.base.uvs)
    # the displaced surface lies on the full-resolution hull it was baked from, which the 300-face base cuts
    # across; and so it comes closer to the true shape (the hull's own error, its wedges, is what remains)
    _, full = capture_surfaces(cameras, masks, config, StageLog())
    base_points = texture_warp.surface_map(dmap.base, dmap.size).points
    displaced = displaced_surface(dmap).points
    base_off, displaced_off = surface_distance(base_points, full), surface_distance(displaced, full)
    assert np.median(displaced_off) < 0.2 * np.median(base_off) and displaced_off.mean() < 0.3 * base_off.mean()
    assert np.median(np.abs(turntable_sdf(displaced))) < 0.85 * np.median(np.abs(turntable_sdf(base_points)))


def test_without_meso_there_is_no_displacement(turntable):
    cameras, images, masks = turntable
    config = CaptureConfig(resolution=64, faces=300, texture=64, memory=None)
    result = build_capture_model(lambda i: images[i][..., :3], masks, cameras, config)
    assert result.displacement is None and "bake" not in result.log.stages


def test_chroma_is_kept_at_full_resolution_up_to_large_atlases():
    assert chroma_factor_for(None, (1008, 1003)) == 1 and chroma_factor_for(None, (2048, 1500)) == 1
    assert chroma_factor_for(None, (4044, 4055)) == 2  # 16 MP textures: 4:2:0, as photos keep it
    assert chroma_factor_for(2, (512, 512)) == 2 and chroma_factor_for(1, (4096, 4096)) == 1  # as asked
