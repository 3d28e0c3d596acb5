"""Capture: counts must agree, images must match their cameras, masks come from files or alpha."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strata.capture.capture import Capture, Light
from strata.core.camera import Camera, intrinsics
from strata.core.errors import InputError
from strata.core.images import write_png

W, H = 12, 8


def camera(name: str = "", width: int = W, height: int = H) -> Camera:
    return Camera(intrinsics(10.0, width, height), np.eye(3), [0.0, 0.0, 3.0], width, height, name)


def image(tmp_path: Path, name: str, channels: int = 3, alpha: np.ndarray | None = None) -> Path:
    pixels = np.full((H, W, channels), 90, dtype=np.uint8)
    if alpha is not None:
        pixels[:, :, 3] = alpha
    write_png(tmp_path / name, pixels)
    return tmp_path / name


def test_counts_must_agree(tmp_path: Path) -> None:
    a = image(tmp_path, "a.png")
    with pytest.raises(InputError) as err:
        Capture([a, a], [camera()], source="cams.json")
    assert (err.value.source, err.value.field) == ("cams.json", "cameras")
    with pytest.raises(InputError, match="no images"):
        Capture([], [])
    with pytest.raises(InputError) as err:
        Capture([a], [camera()], masks=[a, a])
    assert err.value.field == "masks"
    with pytest.raises(InputError) as err:
        Capture([a], [camera()], lights=[])
    assert err.value.field == "lights"


def test_image_size_is_checked_against_the_camera(tmp_path: Path) -> None:
    a = image(tmp_path, "a.png")
    capture = Capture([a], [camera(width=W + 1)])
    with pytest.raises(InputError) as err:
        capture.image(0)
    assert err.value.source == str(a) and "camera says" in err.value.message
    assert Capture([a], [camera()]).image(0).shape == (H, W, 3)


def test_mask_from_file_or_alpha(tmp_path: Path) -> None:
    alpha = np.zeros((H, W), dtype=np.uint8)
    alpha[2:5, 3:9] = 200
    rgba = image(tmp_path, "rgba.png", 4, alpha)
    rgb = image(tmp_path, "rgb.png")
    from_alpha = Capture([rgba], [camera()])
    assert from_alpha.has_silhouettes
    np.testing.assert_array_equal(from_alpha.mask(0), alpha >= 128)
    mask_file = tmp_path / "m.png"
    write_png(mask_file, alpha == 0)
    from_file = Capture([rgb], [camera()], masks=[mask_file])
    assert from_file.has_silhouettes
    np.testing.assert_array_equal(from_file.all_masks()[0], alpha == 0)
    without = Capture([rgb], [camera()])
    assert not without.has_silhouettes
    with pytest.raises(InputError, match="strata segment"):
        without.mask(0)


def test_empty_mask_is_an_error(tmp_path: Path) -> None:
    rgba = image(tmp_path, "rgba.png", 4, np.zeros((H, W), dtype=np.uint8))
    with pytest.raises(InputError, match="empty") as err:
        Capture([rgba], [camera()]).mask(0)
    assert err.value.source == str(rgba)


def test_subset_keeps_everything_aligned(tmp_path: Path) -> None:
    paths = [image(tmp_path, f"{i}.png") for i in range(4)]
    lights = [Light(p.name, np.array([0.0, 0.0, 1.0]), float(i)) for i, p in enumerate(paths)]
    capture = Capture(paths, [camera(p.name) for p in paths], masks=paths, lights=lights, source="s")
    sub = capture.subset([3, 1])
    assert len(sub) == 2 and sub.images == [paths[3], paths[1]] and sub.masks == [paths[3], paths[1]]
    assert [c.name for c in sub.cameras] == ["3.png", "1.png"]
    assert [light.intensity for light in sub.lights] == [3.0, 1.0]
    assert sub.source == "s"
