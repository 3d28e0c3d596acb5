"""The scan route (§6.2): a three-tier model from a scan and photos under known lights, checked against a
Mitsuba 3 stage of a bumpy sphere (and, with the shared data, the Stanford bunny)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from strata.capture.lit_capture import lit_capture
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.eval.relight import psnr
from strata.model.direction_lut import lookup
from strata.model.displacement_bake import bake_displacement, displaced_surface, surface_distance
from strata.model.scan_model import (
    LitPhotos,
    ScanConfig,
    build_scan_model,
    fit_light_appearance,
    group_lights,
    light_frame,
    world_lights,
)
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene, SceneObject
from strata.synthetic.mitsuba_stage import (
    SMALL_STAGE,
    bumpy_sphere,
    mitsuba_unavailable,
    read_stage_info,
    write_mitsuba_capture,
)

needs_mitsuba = pytest.mark.skipif(mitsuba_unavailable() is not None, reason=str(mitsuba_unavailable()))


def load(folder: Path) -> tuple[LitPhotos, np.ndarray]:
    """The stage's photos and which of them are under a held-out light."""
    capture, photos, camera_lights = lit_capture(folder)
    lit = LitPhotos(photos, [capture.mask(i) for i in range(len(capture))], capture.cameras,
                    world_lights(capture.cameras, camera_lights), str(folder))
    light_of = np.array([int(p.name.split("_")[1][1:4]) for p in capture.images])
    return lit, np.isin(light_of, read_stage_info(folder)["test_lights"])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    if mitsuba_unavailable() is not None:
        pytest.skip(mitsuba_unavailable())
    mesh = bumpy_sphere(4)
    lit, held = load(write_mitsuba_capture(tmp_path_factory.mktemp("scan") / "stage", mesh, SMALL_STAGE))
    train = lit.subset(np.flatnonzero(~held))
    return mesh, lit, held, train, build_scan_model(mesh, train, ScanConfig(faces=300, texture=128))


def held_out_psnr(obj: SceneObject, technique: str, lit: LitPhotos, keep: np.ndarray) -> float:
    renderer = FrameRenderer(technique)
    scores = []
    for k in keep:
        frame = renderer.render(Scene((obj,), (DirectionalLight(lit.lights[k]),)), lit.cameras[k])
        scores.append(psnr(linear_to_srgb8(frame.colour), lit.photos[k], lit.masks[k]))
    return float(np.mean(scores))


@needs_mitsuba
def test_the_displaced_surface_lies_on_the_scan_where_the_base_does_not(built):
    mesh, *_, model = built
    lo, hi = mesh.bounds()
    diagonal = float(np.linalg.norm(hi - lo))
    surface = displaced_surface(model.displacement)
    sample = surface.points[::7]
    on_scan = surface_distance(sample, mesh)
    off = model.displacement.base
    corners = off.positions.astype(np.float64)[off.faces[surface.face[::7]]]
    base_points = np.einsum("ni,nij->nj", surface.bary[::7], corners)
    assert np.median(on_scan) < 0.002 * diagonal
    assert np.median(surface_distance(base_points, mesh)) > 3 * np.median(on_scan)


@needs_mitsuba
def test_three_tiers_relight_held_out_lights_within_1_db_of_a_dt_on_the_true_mesh(built):
    mesh, lit, held, train, model = built
    keep = np.flatnonzero(held)
    three = held_out_psnr(SceneObject.displaced(model.displacement, appearance=model.appearance.model.stored()),
                          "software-tetra", lit, keep)
    true_mesh = bake_displacement(mesh, mesh, 128).base  # the true surface, atlased
    reference = fit_light_appearance(true_mesh, mesh, train, (128, 128))
    truth = held_out_psnr(SceneObject.dynamic(reference.model.stored()), "software", lit, keep)
    assert three > 22 and truth > 22
    assert three > truth - 1.0


@needs_mitsuba
def test_the_model_frame_table_is_the_fit_s_table_turned(built):
    """T_s(d) = T_h(Q d): the sphere table the renderer reads agrees with the hemisphere table the fit made."""
    *_, model = built
    appearance = model.appearance
    sphere = appearance.model.lut
    assert sphere.domain == "sphere"
    # the fit's coefficients at its training lights (its texture's coefficients) against the model-frame table
    coefficients = np.concatenate([ch.coefficients for ch in appearance.model.texture.channels], axis=1)
    looked_up = lookup(sphere, appearance.lights)
    assert np.abs(looked_up - coefficients).max() < 0.25 * np.abs(coefficients).max()
    # and a direction turned into the light frame is the light frame's +z only for the lights' mean
    assert np.allclose(appearance.light_frame @ appearance.lights.mean(axis=0) / np.linalg.norm(
        appearance.lights.mean(axis=0)), [0, 0, 1])


def test_photos_of_one_light_share_it_and_a_light_frame_needs_a_hemisphere():
    lights = np.array([[0, 0, 1.0], [0, 0.6, 0.8], [0, 0, 1.0], [0.6, 0, 0.8]])
    distinct, index = group_lights(lights)
    assert len(distinct) == 3 and index.tolist() == [0, 1, 0, 2]
    q = light_frame(distinct)
    assert np.allclose(q @ q.T, np.eye(3)) and (distinct @ q.T)[:, 2].min() > 0.7
    with pytest.raises(InputError, match="more than a hemisphere"):
        light_frame(np.array([[0, 0, 1.0], [0.9, 0, -0.4359], [-0.9, 0, -0.4359]]))  # two lights from behind


@needs_mitsuba
def test_a_scan_outside_the_cameras_is_refused(built):
    mesh, _, _, train, _ = built
    far = replace(mesh, positions=mesh.positions + np.float32([0, 0, -50]))
    with pytest.raises(InputError, match="object outside the cameras"):
        build_scan_model(far, train, ScanConfig(faces=300, texture=64))
    beside = replace(mesh, positions=mesh.positions + np.float32([1.5, 0, 0]))  # in view, off the silhouettes
    with pytest.raises(InputError, match="silhouette"):
        build_scan_model(beside, train, ScanConfig(faces=300, texture=64))


@needs_mitsuba
def test_bad_lights_are_refused_naming_the_field(built):
    mesh, _, _, train, _ = built
    with pytest.raises(InputError, match="lights for"):
        build_scan_model(mesh, replace(train, lights=train.lights[:-1]), ScanConfig(faces=300, texture=64))
    bad = train.lights.copy()
    bad[3] = np.nan
    with pytest.raises(InputError, match="not finite"):
        build_scan_model(mesh, replace(train, lights=bad), ScanConfig(faces=300, texture=64))
    with pytest.raises(InputError, match="faces"):
        build_scan_model(mesh, train, ScanConfig(faces=10**7, texture=64))
