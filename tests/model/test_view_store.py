"""Streamed texture stages: views warped one at a time into a scratch store and fitted within a memory bound
give the dynamic texture that all views in memory give (the same exposure gains, mean, basis and
coefficients), and a bound that cannot hold one view is refused."""

from __future__ import annotations

import numpy as np
import pytest

from strata.capture.hull import HullConfig, visual_hull
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.atlas import build_atlas
from strata.model.capture_model import CaptureConfig, build_capture_model
from strata.model.dynamic_texture import DynamicTextureConfig, fit_plan
from strata.model.exposure import corrected, estimate_exposure
from strata.model.simplify import decimate
from strata.model.texture_memory import texture_plan
from strata.model.texture_warp import texels_per_unit_of, warp_views
from strata.model.view_dependent import fit_view_dependent
from strata.model.view_store import store_views
from strata.synthetic.turntable import render_view, turntable_cameras

SMALL = dict(resolution=48, faces=800, texture=128)


@pytest.fixture(scope="module")
def capture():
    """A small glossy turntable (so the views disagree and the basis has work), its hull and atlas."""
    cameras = turntable_cameras(12, (120, 90))
    shots = [render_view(c, gloss=0.6) for c in cameras]
    masks = [s[..., 3] > 0 for s in shots]
    hull = visual_hull(cameras, masks, HullConfig(resolution=48))
    mesh = TriangleMesh(*decimate(hull.mesh.positions, hull.mesh.faces, 800))
    lo, hi = mesh.bounds()
    atlas = build_atlas(mesh, 128, texels_per_unit_of(cameras, (lo + hi) / 2))
    return cameras, shots, masks, atlas


def _views(capture, stream: bool):
    cameras, shots, masks, atlas = capture
    warp = store_views if stream else warp_views
    views = warp(lambda i: shots[i][..., :3], masks, cameras, atlas.mesh, atlas.size, atlas.texels_per_unit)
    exposure = estimate_exposure(views)
    return corrected(views, exposure), exposure


@pytest.mark.parametrize("missing", ["mean", "em"])
def test_the_streamed_fit_is_the_all_in_memory_fit(capture, missing):
    mesh = capture[3].mesh
    config = DynamicTextureConfig(basis=(6, 2, 2), missing=missing, chunk_texels=1024)
    held, held_exposure = _views(capture, stream=False)
    reference = fit_view_dependent(held, mesh, config)
    stored, exposure = _views(capture, stream=True)
    np.testing.assert_array_equal(exposure.gains, held_exposure.gains)  # the same texels sampled, the same logs
    texels = capture[3].size[0] * capture[3].size[1]
    tight = 4 * 12 * 2048  # two chunks of the 12 views: the stacks go to scratch files, read in several passes
    assert not fit_plan(12, capture[3].size, config, tight).in_memory
    try:
        for memory in (None, tight):
            model = fit_view_dependent(stored, mesh, config, memory=memory)
            for a, b in zip(reference.texture.channels, model.texture.channels, strict=True):
                np.testing.assert_array_equal(a.mean, b.mean)
                np.testing.assert_array_equal(a.coefficients, b.coefficients)
                np.testing.assert_allclose(a.basis, b.basis, rtol=0, atol=1e-6)  # blocks of the same products
                assert a.em_rounds == b.em_rounds
            np.testing.assert_array_equal(reference.lut.table, model.lut.table)
    finally:
        stored.close()
    assert texels > 4 * 2048  # the atlas is larger than two chunks, so the blocks really split it


def test_the_capture_streams_within_its_memory_and_keeps_no_views(capture):
    cameras, shots, masks, _ = capture
    held = build_capture_model(lambda i: shots[i][..., :3], masks, cameras, CaptureConfig(**SMALL))
    streamed = build_capture_model(lambda i: shots[i][..., :3], masks, cameras, CaptureConfig(**SMALL, memory=64 << 20))
    assert held.views is not None and streamed.views is None
    assert "split" not in held.log.stages["texture"]
    split = streamed.log.stages["texture"]["split"]
    assert split.startswith("texture: 12 views × ")
    assert split.endswith(", a channel at a time, within --memory 64.0 MiB")
    for a, b in zip(held.model.texture.channels, streamed.model.texture.channels, strict=True):
        np.testing.assert_array_equal(a.mean, b.mean)
        np.testing.assert_array_equal(a.basis, b.basis)
    assert streamed.log.stages["warp"]["bytes"] < held.log.stages["warp"]["bytes"] / 4  # seen texels only


def test_a_bounded_fit_holds_one_channels_stack_at_a_time():
    config = DynamicTextureConfig(basis=(6, 2, 2), factor=(1, 1, 1))
    free, bounded = fit_plan(12, (100, 80), config), fit_plan(12, (100, 80), config, 1 << 30)
    assert not free.by_channel and free.texels == 3 * 8000 and free.in_memory
    assert bounded.by_channel and bounded.texels == 8000 and bounded.stack_bytes == 12 * (4 * 8000 + 1000)
    assert bounded.summary().endswith(", a channel at a time")


def test_a_bound_that_cannot_hold_one_view_names_the_option(capture):
    cameras, _, _, atlas = capture
    with pytest.raises(InputError) as error:
        texture_plan(1 << 20, cameras, atlas.size, DynamicTextureConfig())
    assert error.value.source == "--memory" and "cannot hold the texture stages for one view" in error.value.message
    plan = texture_plan(64 << 20, cameras, atlas.size, DynamicTextureConfig())
    assert plan.fit.in_memory and plan.stack_memory > plan.fit.stack_bytes
