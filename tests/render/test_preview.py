"""Shaded previews and contact sheets."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.camera import intrinsics, look_at
from strata.core.rasterize import rasterize
from strata.render.preview import BACKGROUND, contact_sheet, shade


def test_shade_lights_the_side_facing_the_light():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    # Camera on -y looking at the origin with z up: world +x is image right.
    camera = look_at([0.0, -4.0, 0.0], np.zeros(3), [0, 0, 1], intrinsics(120.0, 96, 80), 96, 80)
    mask = rasterize(sphere.vertices, sphere.faces, camera).mask
    for light, brighter in (([1.0, 0.0, 0.0], "right"), ([-1.0, -0.2, 0.0], "left")):
        picture = shade(sphere.vertices, sphere.faces, camera, light_dir=light)
        assert picture.shape == (80, 96, 3) and picture.dtype == np.uint8
        assert (picture[~mask] == BACKGROUND).all()
        grey = picture[:, :, 0].astype(float)
        left = grey[:, :48][mask[:, :48]].mean()
        right = grey[:, 48:][mask[:, 48:]].mean()
        assert (right > left + 40) if brighter == "right" else (left > right + 40)
    # Winding does not matter, and the default headlight lights what the camera sees.
    flipped = shade(sphere.vertices, sphere.faces[:, ::-1], camera, light_dir=[1.0, 0.0, 0.0])
    np.testing.assert_array_equal(flipped, shade(sphere.vertices, sphere.faces, camera, light_dir=[1.0, 0.0, 0.0]))
    headlit = shade(sphere.vertices, sphere.faces, camera)
    assert headlit[40, 48, 0] > 150


def test_shade_of_nothing_is_background():
    camera = look_at([0.0, -4.0, 0.0], np.zeros(3), [0, 0, 1], intrinsics(50.0, 20, 10), 20, 10)
    picture = shade(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), camera)
    assert picture.shape == (10, 20, 3) and (picture == BACKGROUND).all()


def test_contact_sheet_tiles_mixed_pictures():
    mask = np.zeros((10, 12), dtype=bool)
    mask[2:5, 3:7] = True
    grey = np.full((6, 8), 30, dtype=np.uint8)
    rgba = np.zeros((10, 12, 4), dtype=np.uint8)
    rgba[..., 1] = 200
    sheet = contact_sheet([mask, grey, rgba], cols=2, gap=2)
    assert sheet.shape == (2 * 10 + 3 * 2, 2 * 12 + 3 * 2, 3) and sheet.dtype == np.uint8
    assert (sheet[2 + 2, 2 + 3] == 255).all() and (sheet[2, 2] == 0).all()
    assert (sheet[2:8, 16:24] == 30).all() and (sheet[8:12, 16:28] == BACKGROUND).all()
    np.testing.assert_array_equal(sheet[14:24, 2:14], rgba[:, :, :3])
    assert (sheet[0] == BACKGROUND).all() and (sheet[14:24, 16:28] == BACKGROUND).all()
    assert contact_sheet([grey], cols=5).shape == (6 + 8, 8 + 8, 3)
    with pytest.raises(ValueError):
        contact_sheet([], cols=2)
    with pytest.raises(ValueError):
        contact_sheet([np.zeros((4, 4), dtype=np.float32)], cols=1)
