"""Planar view variation: marker corners, rectification, pose from the homography, DT against flat, bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from strata.capture.formats.native import read_native
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.model import planar_texture as pt
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.synthetic import planar_relief as pr


@pytest.fixture(scope="module")
def relief(tmp_path_factory):
    return pr.write_planar_relief_capture(tmp_path_factory.mktemp("planar") / "relief", 24, 4, (160, 120))


@pytest.fixture(scope="module")
def flat(tmp_path_factory):
    return pr.write_planar_relief_capture(tmp_path_factory.mktemp("planar") / "flat", 6, 0, (320, 240), relief=0.0,
                                          gloss=False)


def split(folder):
    capture = read_native(folder)
    names = json.loads((folder / pr.SPLIT_FILE).read_text())
    index = {p.name: i for i, p in enumerate(capture.images)}
    return capture, [index[n] for n in names["train"]], [index[n] for n in names["test"]]


@pytest.mark.parametrize("which", ["relief", "flat"])
def test_detected_corners_are_within_a_pixel_of_the_true_ones(request, which):
    folder = request.getfixturevalue(which)
    truth = json.loads((folder / pr.CORNERS_FILE).read_text())
    capture = read_native(folder)
    for i, path in enumerate(capture.images):
        found = pt.detect_corners(capture.image(i), path)
        assert np.abs(found - np.array(truth[path.name])).max() < 1.0, path.name


def test_corner_order_follows_the_blue_marker_when_the_photo_turns(relief):
    capture = read_native(relief)
    pixels = capture.image(3)
    corners = pt.detect_corners(pixels)
    turned = pt.detect_corners(np.ascontiguousarray(np.rot90(pixels)))  # pixel (u, v) goes to (v, W − 1 − u)
    np.testing.assert_allclose(turned, np.column_stack([corners[:, 1], pixels.shape[1] - 1 - corners[:, 0]]),
                               atol=1e-4)


def test_rectified_flat_plate_matches_its_albedo_texture(flat):
    capture = read_native(flat)
    size, block = 80, 5  # 400 board-grid texels span [−1, 1]: 5×5 of them per texture texel
    plate = pr.make_plate(relief=0.0, gloss=False)
    start = (pr.GRID - 400) // 2
    truth = plate.diffuse[start:start + 400, start:start + 400].reshape(size, block, size, block, 3).mean(axis=(1, 3))
    views = pt.rectify_capture(capture, size=size)
    assert views.valid.all()
    for texture, name in zip(views.textures, views.names, strict=True):
        error = texture - truth
        assert np.median(np.abs(error)) < 0.006, name  # measured 0.0013–0.0029 (linear light, values up to 0.55)
        assert abs(error.mean()) < 0.002, name
        shift, _ = cv2.phaseCorrelate(truth.mean(-1).astype(np.float64), texture.mean(-1).astype(np.float64))
        assert np.hypot(*shift) < 0.3, name  # registration: measured under 0.13 texel


def test_validity_mask_marks_texels_outside_the_photo(flat):
    capture = read_native(flat)
    camera = capture.cameras[2]
    truth = np.array(json.loads((flat / pr.CORNERS_FILE).read_text())[capture.images[2].name])
    keep = int(truth[:, 0].mean())  # crop the photo through the middle of the plate
    linear = srgb_to_linear(capture.image(2) / 255.0)[:, :keep]
    texture, valid = pt.rectify(linear, pt.texture_homography(truth, 40), 40)
    rows, cols = np.mgrid[:40, :40]
    plate = np.column_stack([-1 + (cols.ravel() + 0.5) / 20, 1 - (rows.ravel() + 0.5) / 20, np.zeros(1600)])
    u, v = camera.project(plate)[0].T
    expected = ((u >= 0) & (u <= keep - 1) & (v >= 0) & (v <= camera.height - 1)).reshape(40, 40)
    assert 0.2 < expected.mean() < 0.8
    assert (valid == expected).mean() > 0.995  # only texels within rounding of the crop's edge may differ
    assert np.isfinite(texture).all()


def test_pose_from_homography_recovers_the_view_direction(relief):
    capture = read_native(relief)
    views = pt.rectify_capture(capture, size=64)
    for i, camera in enumerate(capture.cameras):
        plate_homography = pt.texture_homography(views.corners[i], 64) @ pt.plate_to_texture(64)
        R, t = pt.pose_from_homography(plate_homography, camera.K)
        centre = -R.T @ t
        assert np.degrees(np.arccos(np.clip(centre @ views.directions[i] / np.linalg.norm(centre), -1, 1))) < 1.0
        assert abs(np.linalg.norm(centre) - pr.DISTANCE) < 0.1
        np.testing.assert_allclose(views.directions[i], pt.view_direction(camera))


def test_dynamic_texture_beats_flat_texture_on_held_out_views(relief):
    capture, train, test = split(relief)
    fitted, held = pt.rectify_capture(capture, train, 64), pt.rectify_capture(capture, test, 64)
    dt = pt.fit_planar(fitted, DynamicTextureConfig(basis=(4, 2, 2))).stored()
    flat = pt.fit_flat(fitted).stored()
    assert dt.parameter == "view" and dt.lut.domain == "hemisphere" and flat.lut is None
    assert dt.nbytes() > flat.nbytes()

    def rms(model):
        return np.mean([np.sqrt(np.mean((model.texture_at(d) - t) ** 2)) for d, t in
                        zip(held.directions, held.textures, strict=True)])

    # measured: 0.039 against 0.056 (linear RGB RMS over the rectified held-out textures)
    assert rms(dt) < 0.8 * rms(flat)
    # the flat texture is the mean rectified texture (at full chroma resolution and unquantized, exactly)
    mean = pt.fit_flat(fitted, factor=(1, 1, 1)).texture_at(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(mean, fitted.textures.mean(axis=0), atol=1e-5)


def test_a_photo_without_its_markers_is_named(relief, tmp_path):
    capture = read_native(relief)
    pixels = capture.image(5).copy()
    truth = np.array(json.loads((relief / pr.CORNERS_FILE).read_text())[capture.images[5].name])
    u, v = np.round(truth[2]).astype(int)
    pixels[v - 6:v + 7, u - 6:u + 7] = 90  # grey over one red marker
    bad = tmp_path / "bad.png"
    write_png(bad, pixels)
    with pytest.raises(InputError) as err:
        pt.detect_corners(pixels, bad)
    assert str(bad) in str(err.value) and "2 red" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(InputError, match="front of the plate"):
        pt.view_direction(pr.view_camera(np.array([0.6, 0.0, -0.8]), (64, 48)))
