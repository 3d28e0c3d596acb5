"""The synthetic planar-relief capture: ray-marched hits, the files it writes, its true corners, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.capture.formats.native import read_native
from strata.core.errors import InputError
from strata.synthetic import planar_relief as pr


@pytest.fixture(scope="module")
def plate():
    return pr.make_plate()


def height_at(plate, points):
    return pr.sample_grid(plate.height[..., None], points[:, 0], points[:, 1], plate.texel)[:, 0]


def test_rays_stop_on_the_relief_where_they_first_reach_it(plate):
    camera = pr.view_camera(np.array([np.cos(0.45), 0.0, np.sin(0.45)]), (120, 90))  # 26° elevation
    hits = pr.trace(camera, plate, supersample=1)
    on_relief = np.isfinite(hits[:, 0]) & (np.abs(hits[:, :2]) < 0.9).all(axis=1)
    assert on_relief.sum() > 800
    p = hits[on_relief]
    assert np.abs(p[:, 2] - height_at(plate, p)).max() < 2e-4  # on the surface
    rows, cols = np.divmod(np.flatnonzero(on_relief), camera.width)
    np.testing.assert_allclose(camera.project(p)[0], np.column_stack([cols, rows]), atol=1e-6)  # on its pixel's ray
    # nothing of the relief lies between the camera and the hit: sample every ray densely up to the hit
    s = np.linspace(0.0, 0.995, 400)[:, None, None]
    between = camera.centre + s * (p - camera.centre)
    flat = between.reshape(-1, 3)
    assert (flat[:, 2] - height_at(plate, flat) > -2e-4).all()
    # the relief does hide parts of the plate: some hits are far from where the ray meets z = 0
    ray = (p - camera.centre) / np.linalg.norm(p - camera.centre, axis=1, keepdims=True)
    plane = camera.centre - (camera.centre[2] / ray[:, 2])[:, None] * ray
    assert np.abs(plane[:, :2] - p[:, :2]).max() > 0.05


def test_a_flat_plate_is_hit_on_the_plane_and_rays_off_the_board_miss():
    flat = pr.make_plate(relief=0.0)
    camera = pr.view_camera(np.array([0.3, -0.4, np.sqrt(0.75)]), (64, 48))
    hits = pr.trace(camera, flat, supersample=1)
    hit = np.isfinite(hits[:, 0])
    _, rays = camera.pixel_to_ray(np.column_stack(np.divmod(np.arange(64 * 48), 64)[::-1]))
    plane = camera.centre - (camera.centre[2] / rays[:, 2])[:, None] * rays
    on_board = (np.abs(plane[:, :2]) <= pr.BOARD).all(axis=1)
    assert 0 < on_board.sum() < len(on_board)
    np.testing.assert_array_equal(hit, on_board)
    np.testing.assert_allclose(hits[hit], plane[hit], atol=1e-5)


def test_capture_folder_with_cameras_split_and_true_corners(tmp_path):
    dest = pr.write_planar_relief_capture(tmp_path / "plate", train=6, test=2, size=(160, 120))
    capture = read_native(dest)
    assert [p.name for p in capture.images] == [f"train_{i:03d}.png" for i in range(6)] + ["test_000.png",
                                                                                           "test_001.png"]
    assert capture.image(0).shape == (120, 160, 3)
    split = json.loads((dest / pr.SPLIT_FILE).read_text())
    assert split == {"train": [p.name for p in capture.images[:6]], "test": ["test_000.png", "test_001.png"]}
    corners = json.loads((dest / pr.CORNERS_FILE).read_text())
    for path, camera in zip(capture.images, capture.cameras, strict=True):
        c = np.array(corners[path.name])
        np.testing.assert_allclose(c, camera.project(np.column_stack([pr.PLATE_CORNERS, np.zeros(4)]))[0])
        assert ((c > 0) & (c < [160 - 1, 120 - 1])).all()
        elevation = np.degrees(np.arcsin(camera.centre[2] / np.linalg.norm(camera.centre)))
        assert pr.ELEVATIONS_DEG[0] <= elevation <= pr.ELEVATIONS_DEG[1]
        # the blue corner marker really is blue and the red ones red, where corners.json says
        pixels = capture.image(capture.images.index(path)).astype(int)
        u, v = np.round(c).astype(int).T
        assert (pixels[v[0], u[0], 2] > 2 * pixels[v[0], u[0], :2]).all()
        assert (pixels[v[1:], u[1:], 0][:, None] > 2 * pixels[v[1:], u[1:], 1:]).all()


def test_view_spiral_holds_out_views_over_all_elevations():
    train, test = pr.view_directions(60, 12)
    assert train.shape == (60, 3) and test.shape == (12, 3)
    np.testing.assert_allclose(np.linalg.norm(np.vstack([train, test]), axis=1), 1.0)
    elevation = np.degrees(np.arcsin(test[:, 2]))
    assert elevation.min() < 30 and elevation.max() > 80


@pytest.mark.parametrize("kwargs, field", [({"train": 3}, "train"), ({"size": (16, 12)}, "size"),
                                           ({"relief": 0.5}, "relief")])
def test_bad_parameters_name_the_field_and_write_nothing(tmp_path, kwargs, field):
    with pytest.raises(InputError) as err:
        pr.write_planar_relief_capture(tmp_path / "plate", **{"train": 6, "test": 1, **kwargs})
    assert err.value.field == field
    assert list(tmp_path.iterdir()) == []
