"""The Mitsuba 3 light stage: a loadable native lit capture whose cameras, lights and shading agree with
Strata's conventions (skips where the optional Mitsuba is not installed)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from strata.capture.lit_capture import lit_capture
from strata.core.colour import srgb_to_linear
from strata.core.rasterize import rasterize
from strata.model.scan_model import group_lights, world_lights
from strata.synthetic.mitsuba_stage import (
    SMALL_STAGE,
    bumpy_sphere,
    mitsuba_unavailable,
    procedural_albedo,
    read_stage_info,
    sphere_placement,
    stage_cameras,
    stage_lights,
    write_mitsuba_capture,
)

pytestmark = pytest.mark.skipif(mitsuba_unavailable() is not None, reason=str(mitsuba_unavailable()))


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    mesh = bumpy_sphere(3)
    return mesh, write_mitsuba_capture(tmp_path_factory.mktemp("mitsuba") / "stage", mesh, SMALL_STAGE)


def test_the_folder_reads_as_a_lit_capture_of_every_view_under_every_light(stage):
    _, folder = stage
    capture, photos, camera_lights = lit_capture(folder)
    assert len(photos) == SMALL_STAGE.views * SMALL_STAGE.lights
    distinct, index = group_lights(world_lights(capture.cameras, camera_lights))
    # the per-camera light directions of one light turn back into one world direction
    assert len(distinct) == SMALL_STAGE.lights and np.bincount(index).tolist() == [SMALL_STAGE.views] * len(distinct)
    assert np.allclose(distinct, stage_lights(SMALL_STAGE), atol=1e-9)
    info = read_stage_info(folder)
    assert len(info["test_lights"]) == SMALL_STAGE.test_lights and info["variant"] == "scalar_rgb"


def test_masks_are_where_strata_s_rasterizer_puts_the_mesh(stage):
    """Mitsuba's camera frame (x left, y up) converted right: a flip or a half-pixel shift would cost IoU."""
    mesh, folder = stage
    capture = lit_capture(folder)[0]
    for i, camera in enumerate(stage_cameras(mesh, SMALL_STAGE)):
        ours = rasterize(mesh.positions, mesh.faces, camera).mask
        theirs = capture.mask(i * SMALL_STAGE.lights)
        assert (ours & theirs).sum() / (ours | theirs).sum() > 0.97


def test_the_photos_are_lambertian_under_the_recorded_light(stage):
    """Where no shadow falls, a pixel is ρ E max(0, n·l) / π: the light's sign, irradiance and albedo as recorded."""
    mesh, folder = stage
    capture, photos, camera_lights = lit_capture(folder)
    lo, hi = (b.astype(np.float64) for b in mesh.bounds())
    normals = mesh.vertex_normals().astype(np.float64)
    ratios = []
    for k in range(0, len(photos), 7):
        camera = capture.cameras[k]
        light = camera.R.T @ camera_lights[k]
        raster = rasterize(mesh.positions, mesh.faces, camera)
        inside = raster.mask & capture.mask(k)
        face, b12 = raster.face[inside], raster.bary[inside].astype(np.float64)
        bary = np.column_stack([1 - b12.sum(axis=1), b12])
        corners = mesh.faces[face]
        point = np.einsum("ni,nij->nj", bary, mesh.positions.astype(np.float64)[corners])
        n = np.einsum("ni,nij->nj", bary, normals[corners])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        shading = SMALL_STAGE.irradiance * np.maximum(n @ light, 0)[:, None] / np.pi
        predicted = procedural_albedo(point, lo, hi) * shading
        seen = srgb_to_linear(photos[k][inside] / 255.0)
        lit = predicted.sum(axis=1) > 0.2
        ratios.append(seen[lit].sum(axis=1) / predicted[lit].sum(axis=1))
    assert np.median(np.concatenate(ratios)) == pytest.approx(1.0, abs=0.05)


def test_the_matte_sphere_is_in_the_photos_but_not_in_the_masks(tmp_path):
    mesh = bumpy_sphere(2)
    config = replace(SMALL_STAGE, views=1, lights=3, test_lights=0, sphere=True)
    folder = write_mitsuba_capture(tmp_path / "stage", mesh, config)
    capture, photos, _ = lit_capture(folder)
    camera = capture.cameras[0]
    centre, _ = sphere_placement(mesh, config)
    uv, _ = camera.project(centre[None])
    u, v = np.rint(uv[0]).astype(int)
    assert photos[0][v, u].max() > 40 and not capture.mask(0)[v, u]
    assert capture.mask(0).sum() > 100
