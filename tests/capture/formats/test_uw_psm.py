"""Reading the UW psmImages layout: the real buddha folder, and small broken copies of it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from strata.capture.formats.uw_psm import UW_TO_CAMERA, is_uw_psm, read_uw_psm
from strata.core.errors import InputError


def test_buddha_reads_as_a_lit_capture_with_one_fixed_camera(uw_dir):
    capture = read_uw_psm(uw_dir / "buddha")
    assert len(capture) == 12
    assert [p.name for p in capture.images] == [f"buddha.{i}.tga" for i in range(12)]
    assert capture.image(11).shape == (340, 512, 3)
    for cam in capture.cameras:
        np.testing.assert_array_equal(cam.R, np.eye(3))
        np.testing.assert_array_equal(cam.t, np.zeros(3))
        np.testing.assert_allclose(cam.K, [[512, 0, 255.5], [0, 512, 169.5], [0, 0, 1]])
    mask = capture.mask(0)
    assert mask.shape == (340, 512) and 0.05 < mask.mean() < 0.5
    file_lights = np.loadtxt(uw_dir / "lights.txt", skiprows=1)
    for light, row in zip(capture.lights, file_lights, strict=True):
        np.testing.assert_allclose(light.direction, UW_TO_CAMERA @ row, atol=1e-6)
        assert abs(np.linalg.norm(light.direction) - 1) < 1e-12 and light.direction[2] < 0
    assert capture.lights[0].file == "buddha.0.tga"


def test_detection(uw_dir, tmp_path):
    assert all(is_uw_psm(uw_dir / name) for name in ("buddha", "chrome", "gray"))
    assert not is_uw_psm(uw_dir) and not is_uw_psm(tmp_path)


def make_object(tmp_path: Path, count: int = 3, lights: list[str] | None = None, size=(8, 6)) -> Path:
    """A tiny psmImages copy: ``count`` images of a grey square, a mask, and lights.txt beside the folder."""
    folder = tmp_path / "cube"
    folder.mkdir(parents=True)
    for i in range(count):
        Image.new("RGB", size, (40 + 20 * i, 60, 80)).save(folder / f"cube.{i}.tga")
    Image.new("RGB", size, (255, 255, 255)).save(folder / "cube.mask.tga")
    rows = lights if lights is not None else ["0 0 1", "0.6 0 0.8", "0 -0.6 0.8"][:count]
    (tmp_path / "lights.txt").write_text(f"{len(rows)}\n" + "\n".join(rows) + "\n")
    return folder


def test_a_tiny_copy_reads(tmp_path):
    capture = read_uw_psm(make_object(tmp_path))
    np.testing.assert_allclose([light.direction for light in capture.lights],
                               [[0, 0, -1], [0.6, 0, -0.8], [0, 0.6, -0.8]], atol=1e-12)
    assert capture.cameras[0].width == 8 and capture.cameras[0].height == 6


def test_lights_txt_inside_the_folder_wins(tmp_path):
    folder = make_object(tmp_path)
    (folder / "lights.txt").write_text("3\n0.8 0 0.6\n0 0.8 0.6\n0 0 1\n")
    capture = read_uw_psm(folder)
    np.testing.assert_allclose(capture.lights[0].direction, [0.8, 0, -0.6], atol=1e-12)
    assert Path(capture.source) == folder / "lights.txt"


def check_error(folder: Path, source_name: str, field: str, words: str) -> None:
    with pytest.raises(InputError) as info:
        read_uw_psm(folder)
    assert Path(info.value.source).name == source_name and info.value.field == field
    assert words in info.value.message


def test_light_count_differs_from_image_count(tmp_path):
    folder = make_object(tmp_path, count=3, lights=["0 0 1", "0.6 0 0.8"])
    check_error(folder, "lights.txt", "count", "2 lights for 3 images")


def test_count_line_disagrees_with_the_lights_listed(tmp_path):
    folder = make_object(tmp_path)
    (tmp_path / "lights.txt").write_text("4\n0 0 1\n0.6 0 0.8\n0 -0.6 0.8\n")
    check_error(folder, "lights.txt", "count", "says 4 lights but 3 follow")


def test_non_unit_light(tmp_path):
    folder = make_object(tmp_path, lights=["0 0 1", "0.6 0 0.9", "0 -0.6 0.8"])
    check_error(folder, "lights.txt", "light 1", "not a unit vector")


def test_light_behind_the_object(tmp_path):
    folder = make_object(tmp_path, lights=["0 0 1", "0.6 0 0.8", "0 0.6 -0.8"])
    check_error(folder, "lights.txt", "light 2", "behind the object")


def test_non_numeric_light(tmp_path):
    folder = make_object(tmp_path, lights=["0 0 1", "0.6 zero 0.8", "0 -0.6 0.8"])
    check_error(folder, "lights.txt", "light 1", "not numeric")


def test_images_of_different_sizes(tmp_path):
    folder = make_object(tmp_path)
    Image.new("RGB", (9, 6), (50, 50, 50)).save(folder / "cube.2.tga")
    check_error(folder, "cube.2.tga", "size", "is 9×6 but cube.0.tga is 8×6")


def test_an_all_black_image(tmp_path):
    folder = make_object(tmp_path)
    Image.new("RGB", (8, 6), (0, 0, 0)).save(folder / "cube.1.tga")
    check_error(folder, "cube.1.tga", "image", "all black")


def test_a_gap_in_the_numbering(tmp_path):
    folder = make_object(tmp_path)
    (folder / "cube.1.tga").unlink()
    check_error(folder, "cube", "images", "cube.1.tga is missing")


def test_missing_mask_and_lights(tmp_path):
    folder = make_object(tmp_path)
    (folder / "cube.mask.tga").unlink()
    check_error(folder, "cube", "mask", "cube.mask.tga not found")
    shutil.rmtree(folder)
    folder = make_object(tmp_path / "other")
    (tmp_path / "other" / "lights.txt").unlink()
    check_error(folder, "cube", "lights.txt", "not found")
