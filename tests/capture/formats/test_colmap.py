"""COLMAP text model: quaternions, pixel-centre shift, models, exact round trip and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from camera_cases import assert_same_cameras, random_cameras
from scipy.spatial.transform import Rotation

from strata.capture.formats.colmap import quaternion_to_rotation, read_colmap
from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import write_png

W, H = 14, 9


def write_colmap(folder: Path, cameras: list[Camera], model_dir: str = "sparse/0") -> Path:
    """One PINHOLE camera per image, written in COLMAP's pixel convention (top-left pixel centre at 0.5)."""
    model = folder / model_dir
    model.mkdir(parents=True, exist_ok=True)
    (folder / "images").mkdir(exist_ok=True)
    cam_lines = ["# Camera list with one line of data per camera:", "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]"]
    img_lines = ["# Image list with two lines of data per image:",
                 "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for i, cam in enumerate(cameras, start=1):
        (folder / "images" / cam.name).parent.mkdir(parents=True, exist_ok=True)
        write_png(folder / "images" / cam.name, np.full((cam.height, cam.width, 3), 3 * i, dtype=np.uint8))
        params = " ".join(repr(float(v)) for v in (cam.K[0, 0], cam.K[1, 1], cam.K[0, 2] + 0.5, cam.K[1, 2] + 0.5))
        cam_lines.append(f"{i} PINHOLE {cam.width} {cam.height} {params}")
        x, y, z, w = Rotation.from_matrix(cam.R).as_quat()  # scipy: scalar last
        numbers = " ".join(repr(float(v)) for v in (w, x, y, z, *cam.t))
        img_lines += [f"{i} {numbers} {i} {cam.name}", "" if i % 2 else "1.5 2.5 -1 3.0 4.0 7"]
    (model / "cameras.txt").write_text("\n".join(cam_lines) + "\n")
    (model / "images.txt").write_text("\n".join(img_lines) + "\n")
    return model / "images.txt"


def test_quaternion_matches_scipy() -> None:
    rng = np.random.default_rng(11)
    for R in Rotation.random(20, random_state=rng):
        x, y, z, w = R.as_quat()
        np.testing.assert_allclose(quaternion_to_rotation(np.array([w, x, y, z]) * 3.0), R.as_matrix(), atol=1e-12)


@pytest.mark.parametrize("model_dir", [".", "sparse/0", "sparse"])
def test_round_trip_sorted_by_name(tmp_path: Path, model_dir: str) -> None:
    cams = random_cameras(np.random.default_rng(12), ["c.png", "a.png", "sub/b.png"], W, H)
    source = write_colmap(tmp_path, cams, model_dir)
    capture = read_colmap(tmp_path)
    assert capture.source == str(source) and capture.masks is None
    assert_same_cameras(sorted(cams, key=lambda c: c.name), capture.cameras)
    assert capture.images == [tmp_path / "images" / n for n in ("a.png", "c.png", "sub/b.png")]


def test_models_and_pixel_centre_shift(tmp_path: Path) -> None:
    source = write_colmap(tmp_path, random_cameras(np.random.default_rng(13), ["a.png", "b.png", "c.png"], W, H))
    (source.parent / "cameras.txt").write_text(f"1 SIMPLE_PINHOLE {W} {H} 30 7 4.5\n"
                                               f"2 OPENCV {W} {H} 30 31 7 4.5 0 0 0 0\n"
                                               f"3 SIMPLE_RADIAL {W} {H} 30 7 4.5 0\n")
    a, b, c = read_colmap(tmp_path).cameras
    np.testing.assert_array_equal(a.K, [[30, 0, 6.5], [0, 30, 4.0], [0, 0, 1]])
    np.testing.assert_array_equal(b.K, [[30, 0, 6.5], [0, 31, 4.0], [0, 0, 1]])
    np.testing.assert_array_equal(c.K, a.K)


def test_import_to_native_reads_the_same(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(14), ["b.jpg.png", "a.png"], W, H)
    write_colmap(tmp_path / "colmap", cams)
    assert main(["import", str(tmp_path / "colmap"), "-o", str(tmp_path / "native")]) == 0
    assert_same_cameras(sorted(cams, key=lambda c: c.name), read_native(tmp_path / "native").cameras)


def _replace(path: Path, line: int, index: int, value: str) -> None:
    lines = path.read_text().splitlines()
    tokens = lines[line - 1].split()
    tokens[index] = value
    lines[line - 1] = " ".join(tokens)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(("file", "line", "index", "value", "field", "message"), [
    ("cameras.txt", 3, 1, "FISH", "line 3 (camera 1).MODEL", "FISH is not"),
    ("cameras.txt", 4, 7, "1e400", "line 4 (camera 2).PARAMS", "non-finite"),
    ("cameras.txt", 4, 7, "x", "line 4 (camera 2).PARAMS", "not a number"),
    ("cameras.txt", 3, 2, "-14", "line 3 (camera 1).WIDTH", "whole number"),
    ("images.txt", 4, 6, "nan", "line 4 (a.png).TX TY TZ", "non-finite"),
    ("images.txt", 6, 8, "9", "line 6 (b.png).CAMERA_ID", "camera 9 is not in"),
    ("images.txt", 6, 9, "zz.png", "line 6 (zz.png).NAME", "no such image"),
    ("images.txt", 6, 9, "a.png", "line 6 (a.png).NAME", "registered twice"),
    ("images.txt", 4, 1, "0", "line 4 (a.png).QW QX QY QZ", "zero quaternion"),
])
def test_errors_name_line_and_field(tmp_path: Path, file: str, line: int, index: int, value: str, field: str,
                                    message: str) -> None:
    write_colmap(tmp_path, random_cameras(np.random.default_rng(15), ["a.png", "b.png"], W, H))
    path = tmp_path / "sparse" / "0" / file
    if "QW" in field:
        for i in range(1, 5):
            _replace(path, line, i, value)
    else:
        _replace(path, line, index, value)
    with pytest.raises(InputError, match=message) as err:
        read_colmap(tmp_path)
    assert err.value.source == str(path) and err.value.field == field


def test_distortion_and_parameter_count(tmp_path: Path) -> None:
    source = write_colmap(tmp_path, random_cameras(np.random.default_rng(16), ["a.png"], W, H))
    cameras_txt = source.parent / "cameras.txt"
    cameras_txt.write_text(f"1 RADIAL {W} {H} 30 7 4.5 0.01 0\n")
    with pytest.raises(InputError, match=r"k1 = 0\.01.*undistort") as err:
        read_colmap(tmp_path)
    assert (err.value.source, err.value.field) == (str(cameras_txt), "line 1 (camera 1).PARAMS")
    cameras_txt.write_text(f"1 PINHOLE {W} {H} 30 7 4.5\n")
    with pytest.raises(InputError, match="takes 4 parameters"):
        read_colmap(tmp_path)


def test_other_pycolmap_models_are_read_but_left_to_strata_import(tmp_path: Path) -> None:
    pytest.importorskip("pycolmap")
    source = write_colmap(tmp_path, random_cameras(np.random.default_rng(19), ["a.png"], W, H))
    cameras_txt = source.parent / "cameras.txt"
    cameras_txt.write_text(f"1 FULL_OPENCV {W} {H} 30 30 7 4.5 0 0 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match=r"FULL_OPENCV model\) is not read here: `strata import` undistorts") as err:
        read_colmap(tmp_path)
    assert (err.value.source, err.value.field) == (str(cameras_txt), "line 1 (camera 1).MODEL")
    cameras_txt.write_text(f"1 FULL_OPENCV {W} {H} 30 30 7 4.5\n")  # its parameter list comes from pycolmap
    with pytest.raises(InputError, match=r"takes 12 parameters \(fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6\)"):
        read_colmap(tmp_path)


def test_points_lines_are_required(tmp_path: Path) -> None:
    source = write_colmap(tmp_path, random_cameras(np.random.default_rng(18), ["a.png", "b.png", "c.png"], W, H))
    lines = source.read_text().splitlines()
    source.write_text("\n".join(line for line in lines if line and line[0].isdigit() and " -1 " not in line))
    with pytest.raises(InputError, match="two lines per image") as err:
        read_colmap(tmp_path)
    assert (err.value.source, err.value.field) == (str(source), "line 2")


def test_every_image_must_be_registered(tmp_path: Path) -> None:
    source = write_colmap(tmp_path, random_cameras(np.random.default_rng(17), ["a.png", "b.png"], W, H))
    write_png(tmp_path / "images" / "unregistered.png", np.zeros((H, W), dtype=np.uint8))
    with pytest.raises(InputError, match=r"unregistered\.png has no camera") as err:
        read_colmap(tmp_path)
    assert err.value.source == str(source)
    (tmp_path / "images").rename(tmp_path / "photos")
    with pytest.raises(InputError, match="images/"):
        read_colmap(tmp_path)
