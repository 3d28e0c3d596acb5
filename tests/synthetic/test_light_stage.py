"""The synthetic light stage: a loadable native capture whose spheres give back the true light directions,
and whose held-out lights a larger dynamic-texture basis relights better."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.capture.formats import load_capture
from strata.capture.light_estimation import Circle, angle_deg, chrome_light, luminance, matte_light
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.errors import InputError
from strata.eval.relight import dynamic_texture_method, psnr, to_surface_frame
from strata.synthetic.light_stage import (
    INFO_FILE,
    MIN_ELEVATION_DEG,
    light_directions,
    render_light_stage,
    scene_layout,
    write_light_stage_capture,
)

SIZE = (128, 96)
DEFAULT_SIZE = (256, 192)


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    folder = write_light_stage_capture(tmp_path_factory.mktemp("ls") / "stage", size=SIZE)
    return folder, load_capture(folder), json.loads((folder / INFO_FILE).read_text())


def test_capture_loads_with_lights_and_masks(stage):
    folder, capture, info = stage
    assert len(capture) == 80 and capture.lights is not None and capture.masks is not None
    assert len(info["train"]) == 64 and len(info["test"]) == 16 and not set(info["train"]) & set(info["test"])
    assert [p.name for p in capture.images] == info["train"] + info["test"]
    assert capture.image(0).shape == (SIZE[1], SIZE[0], 3)
    mask = capture.mask(5)
    assert 0.3 < mask.mean() < 0.8 and np.array_equal(mask, capture.mask(70))
    lights = np.stack([light.direction for light in capture.lights])
    np.testing.assert_allclose(lights, info["camera_directions"], atol=1e-12)
    surface = to_surface_frame(lights)
    assert np.degrees(np.arcsin(surface[:, 2])).min() >= MIN_ELEVATION_DEG - 1e-9
    assert not list(folder.parent.glob(".stage.*"))  # written atomically: no temporary left behind


def test_spheres_give_the_true_directions():
    """At the default size (sphere radius 43.5 px): on a radius-20 px sphere a 3° light's highlight is under a
    pixel wide and the 3×3 median filter of :func:`highlight` removes it."""
    train, test = light_directions(64, 16)
    layout = {k: Circle(**v) for k, v in scene_layout(*DEFAULT_SIZE).items() if k != "relief"}
    for d in (*train[[0, 21, 50, 63]], *test[[2, 15]]):
        lum = luminance(linear_to_srgb8(render_light_stage(d, DEFAULT_SIZE)))
        truth = d * np.array([1.0, -1.0, -1.0])
        assert angle_deg(chrome_light(lum, layout["chrome"]), truth) < 2.0
        assert angle_deg(matte_light(lum, layout["matte"]).direction, truth) < 2.0


def test_more_basis_images_relight_held_out_lights_better(stage):
    _, capture, _ = stage
    mask = capture.mask(0)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    photos = np.stack([capture.image(i)[box] for i in range(len(capture))])
    lights = to_surface_frame(np.stack([light.direction for light in capture.lights]))
    train, held = np.arange(64), np.array([64, 70, 75, 79])
    linear = srgb_to_linear(photos[train] / 255.0).astype(np.float32)
    scores = {}
    for y in (1, 8):
        render, _ = dynamic_texture_method((y, 2 if y > 1 else 1, 2 if y > 1 else 1)).fit(linear, lights[train])
        scores[y] = np.mean([psnr(linear_to_srgb8(render(lights[j])), photos[j], mask[box]) for j in held])
    assert scores[8] > scores[1] + 4.0, scores  # measured: 29.2 vs 22.4 dB


def test_directions_are_disjoint_and_on_the_cap():
    train, test = light_directions(60, 12, seed=3)
    assert train.shape == (60, 3) and test.shape == (12, 3)
    np.testing.assert_allclose(np.linalg.norm(np.concatenate([train, test]), axis=1), 1.0)
    assert np.min(np.linalg.norm(train[:, None] - test[None], axis=2)) > 1e-3


@pytest.mark.parametrize("train, test", [(5, 16), (0, 16), (64, 0)])
def test_bad_counts_are_refused(tmp_path, train, test):
    with pytest.raises(InputError):
        write_light_stage_capture(tmp_path / "bad", train=train, test=test, size=SIZE)
    assert not (tmp_path / "bad").exists()


def test_too_small_an_image_is_refused(tmp_path):
    with pytest.raises(InputError, match="too small"):
        write_light_stage_capture(tmp_path / "bad", size=(24, 16))
