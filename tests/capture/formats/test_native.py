"""Native folder: write → read is exact, writing is atomic, and bad folders fail naming file and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from camera_cases import assert_same_cameras, random_cameras
from PIL import Image

from strata.capture.capture import Capture, Light
from strata.capture.formats.native import read_native, write_native
from strata.core.errors import InputError
from strata.core.images import write_png


def make_capture(folder: Path, n: int = 3, suffix: str = ".png", alpha: bool = True) -> Capture:
    rng = np.random.default_rng(n)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        pixels = rng.integers(0, 256, size=(9, 13, 4 if alpha else 3), dtype=np.uint8)
        if alpha:
            pixels[:, :, 3] = 0
            pixels[2:6, 3 + i:9, 3] = 255
        path = folder / f"view{i}{suffix}"
        Image.fromarray(pixels).save(path)  # format from the suffix
        paths.append(path)
    return Capture(paths, random_cameras(rng, [p.name for p in paths], 13, 9), source="test")


def test_round_trip_is_exact(tmp_path: Path) -> None:
    src = make_capture(tmp_path / "src")
    src.lights = [Light(p.name, np.array([0.0, 0.6, -0.8]), 0.5 + i) for i, p in enumerate(src.images)]
    out = write_native(src, tmp_path / "out")
    back = read_native(out)
    assert_same_cameras(src.cameras, back.cameras, atol=0.0, names=False)
    assert [p.name for p in back.images] == [p.name for p in src.images]
    for a, b in zip(src.images, back.images, strict=True):
        assert a.read_bytes() == b.read_bytes()
    assert back.masks is not None  # written from the alpha channels
    for i in range(len(src)):
        np.testing.assert_array_equal(back.mask(i), src.mask(i))
    np.testing.assert_allclose([light.direction for light in back.lights], [[0.0, 0.6, -0.8]] * 3)
    assert [light.intensity for light in back.lights] == [0.5, 1.5, 2.5]
    assert not list(tmp_path.glob(".out*")), "no temporary folder is left behind"


def test_rgb_capture_gets_no_masks_and_others_are_re_encoded(tmp_path: Path) -> None:
    src = make_capture(tmp_path / "src", suffix=".bmp", alpha=False)
    back = read_native(write_native(src, tmp_path / "out"))
    assert back.masks is None and not (tmp_path / "out" / "masks").exists()
    assert [p.name for p in back.images] == ["view0.png", "view1.png", "view2.png"]
    for i in range(len(src)):
        np.testing.assert_array_equal(back.image(i), src.image(i))
    assert_same_cameras(src.cameras, back.cameras, atol=0.0, names=False)


def test_given_masks_are_written(tmp_path: Path) -> None:
    src = make_capture(tmp_path / "src", alpha=False)
    masks = [np.eye(9, 13, dtype=bool) for _ in range(3)]
    back = read_native(write_native(src, tmp_path / "out", masks=masks))
    np.testing.assert_array_equal(back.mask(2), masks[2])
    with pytest.raises(InputError, match="camera says"):
        write_native(src, tmp_path / "bad", masks=[np.ones((3, 3), dtype=bool)] * 3)
    assert not (tmp_path / "bad").exists()


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    src = make_capture(tmp_path / "src")
    data = src.images[2].read_bytes()
    src.images[2].write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as err:
        write_native(src, tmp_path / "out")
    assert err.value.source == str(src.images[2]) and err.value.field == "image"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src"]


def test_clashing_names_are_refused(tmp_path: Path) -> None:
    a = make_capture(tmp_path / "a", n=2)
    b = make_capture(tmp_path / "b", n=2)
    both = Capture(a.images + b.images, a.cameras + b.cameras, source="both")
    with pytest.raises(InputError, match="share the name") as err:
        write_native(both, tmp_path / "out")
    assert err.value.source == "both"


def _native(tmp_path: Path) -> Path:
    return write_native(make_capture(tmp_path / "src"), tmp_path / "native")


def test_extra_image_without_camera(tmp_path: Path) -> None:
    folder = _native(tmp_path)
    write_png(folder / "images" / "zz.png", np.zeros((9, 13), dtype=np.uint8))
    with pytest.raises(InputError, match=r"3 cameras for 4 images.*zz\.png") as err:
        read_native(folder)
    assert err.value.source == str(folder / "cameras.json") and err.value.field == "cameras"


@pytest.mark.parametrize(("edit", "field"), [
    (lambda e: e[1].update(file="nope.png"), "nope.png.file"),
    (lambda e: e[0].pop("R"), "view0.png.R"),
    (lambda e: e[2]["t"].__setitem__(1, float("nan")), "view2.png.t"),
    (lambda e: e.append(dict(e[0])), "cameras"),
    (lambda e: e[0].update(width=float("nan")), "view0.png.width"),
    (lambda e: e[0].update(height=float("inf")), "view0.png.height"),
    (lambda e: e[1]["K"][0].__setitem__(0, "20"), "view1.png.K"),
    (lambda e: e[1].update(t=[True, False, False]), "view1.png.t"),
    (lambda e: e[2].update(distortion=[0.1, 0, 0, 0, 0]), "view2.png.distortion"),
    (lambda e: e[2].update(file="../view2.png"), "../view2.png.file"),
])
def test_bad_cameras_json(tmp_path: Path, edit, field: str) -> None:
    folder = _native(tmp_path)
    entries = json.loads((folder / "cameras.json").read_text())
    edit(entries)
    (folder / "cameras.json").write_text(json.dumps(entries))
    with pytest.raises(InputError) as err:
        read_native(folder)
    assert err.value.source == str(folder / "cameras.json") and err.value.field == field


def test_bad_masks_and_lights(tmp_path: Path) -> None:
    folder = _native(tmp_path)
    (folder / "masks" / "view1.png").unlink()
    with pytest.raises(InputError) as err:
        read_native(folder)
    assert (err.value.source, err.value.field) == (str(folder / "masks"), "view1")
    (folder / "masks").rename(tmp_path / "gone")
    (folder / "lights.json").write_text(json.dumps([{"file": "view0.png", "direction": [0, 0, 1]}]))
    with pytest.raises(InputError, match=r"no light for view1\.png") as err:
        read_native(folder)
    assert err.value.source == str(folder / "lights.json")
    (folder / "lights.json").write_text("[{")
    with pytest.raises(InputError, match="not valid JSON"):
        read_native(folder)


def test_all_zero_distortion_is_accepted(tmp_path: Path) -> None:
    folder = _native(tmp_path)
    entries = json.loads((folder / "cameras.json").read_text())
    entries[0]["distortion"] = [0, 0, 0, 0, 0]
    (folder / "cameras.json").write_text(json.dumps(entries))
    assert len(read_native(folder)) == 3


@pytest.mark.parametrize(("light", "field", "message"), [
    ({"file": ["view0.png"], "direction": [0, 0, 1]}, "lights[0].file", "expected a non-empty string"),
    ({"file": "view0.png", "direction": [0, 0, 1], "intensity": 0}, "view0.png.intensity", "must be positive"),
    ({"file": "view0.png", "direction": [0, 0, 1], "intensity": -1}, "view0.png.intensity", "must be positive"),
    ({"file": "view0.png", "direction": [0, 0, 1], "intensity": True}, "view0.png.intensity", "expected a number"),
    ({"file": "view0.png", "direction": ["0", 0, 1]}, "view0.png.direction", "expected a list of 3 numbers"),
    ({"file": "view0.png", "direction": [0, 0, 1e999]}, "view0.png.direction", "non-finite"),
])
def test_bad_light_fields(tmp_path: Path, light: dict, field: str, message: str) -> None:
    folder = _native(tmp_path)
    (folder / "lights.json").write_text(json.dumps([light]))
    with pytest.raises(InputError, match=message) as err:
        read_native(folder)
    assert (err.value.source, err.value.field) == (str(folder / "lights.json"), field)
