"""Middlebury ``_par.txt``: exact round trip, the real dino ring, and errors naming line and field."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from camera_cases import assert_same_cameras, random_cameras

from strata.capture.formats.middlebury import read_middlebury
from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import write_png

W, H = 11, 7


def write_middlebury(folder: Path, cameras: list[Camera]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    lines = [str(len(cameras))]
    for cam in cameras:
        write_png(folder / cam.name, np.full((cam.height, cam.width, 3), 40, dtype=np.uint8))
        numbers = [*cam.K.ravel(), *cam.R.ravel(), *cam.t]
        lines.append(" ".join([cam.name, *(repr(float(v)) for v in numbers)]))
    par = folder / "obj_par.txt"
    par.write_text("\n".join(lines) + "\n")
    return par


def test_round_trip(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(3), [f"obj{i:04d}.png" for i in range(5)], W, H, skew=True)
    par = write_middlebury(tmp_path / "mb", cams)
    capture = read_middlebury(tmp_path / "mb")
    assert capture.masks is None and capture.source == str(par)
    assert_same_cameras(cams, capture.cameras)
    assert read_middlebury(par).images == capture.images  # the file itself works too


def test_import_to_native_reads_the_same(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(4), [f"obj{i:04d}.png" for i in range(3)], W, H, skew=True)
    write_middlebury(tmp_path / "mb", cams)
    assert main(["import", str(tmp_path / "mb"), "-o", str(tmp_path / "native")]) == 0
    native = read_native(tmp_path / "native")
    assert_same_cameras(cams, native.cameras)
    assert native.masks is None
    for cam, p in zip(cams, native.images, strict=True):
        assert p.read_bytes() == (tmp_path / "mb" / cam.name).read_bytes()


def test_dino_sparse_ring(dino_dir: Path) -> None:
    capture = read_middlebury(dino_dir)
    assert len(capture) == 16 and capture.masks is None
    assert all((c.width, c.height) == (640, 480) for c in capture.cameras)
    # the tight bounding box from the data set's README
    lo, hi = np.array([-0.061897, -0.018874, -0.057845]), np.array([0.010897, 0.068227, 0.015495])
    centre = (lo + hi) / 2
    distances = np.array([np.linalg.norm(c.centre - centre) for c in capture.cameras])
    assert distances.std() / distances.mean() < 0.02, distances  # a ring: measured 0.6%, all ≈ 0.65
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    for i, cam in enumerate(capture.cameras):
        assert cam.in_frustum(centre[None])[0], cam.name
        # every bright pixel (README threshold 0.19) lies within the box's projection (measured: all of them)
        ys, xs = np.nonzero(capture.image(i).max(axis=2) > 0.19 * 255)
        uv, z = cam.project(corners)
        assert np.all(z > 0)
        inside = (xs >= uv[:, 0].min()) & (xs <= uv[:, 0].max()) & (ys >= uv[:, 1].min()) & (ys <= uv[:, 1].max())
        assert inside.mean() > 0.99, (cam.name, inside.mean())


def _broken(tmp_path: Path, edit) -> Path:
    cams = random_cameras(np.random.default_rng(5), [f"obj{i:04d}.png" for i in range(3)], W, H, skew=True)
    par = write_middlebury(tmp_path / "mb", cams)
    lines = par.read_text().splitlines()
    edit(lines)
    par.write_text("\n".join(lines) + "\n")
    return par


def _replace_token(lines: list[str], line: int, index: int, value: str) -> None:
    tokens = lines[line].split()
    tokens[index] = value
    lines[line] = " ".join(tokens)


@pytest.mark.parametrize(("edit", "field", "message"), [
    (lambda lines: lines.pop(), "line 1 (count)", "says 3 views but 2 lines follow"),
    (lambda lines: lines.__setitem__(0, "three"), "line 1 (count)", "expected the number of views"),
    (lambda lines: _replace_token(lines, 3, 21, "nan"), "line 4 (obj0002.png).t", "non-finite"),
    (lambda lines: _replace_token(lines, 2, 1, "1,5"), "line 3 (obj0001.png).K", "not a number"),
    (lambda lines: _replace_token(lines, 1, 12, "3.0"), "line 2 (obj0000.png).R", "not a rotation"),
    (lambda lines: lines.__setitem__(2, lines[2] + " 1.0"), "line 3", "got 23 fields"),
    (lambda lines: _replace_token(lines, 1, 0, "missing.png"), "line 2 (missing.png).imgname", "no such image"),
])
def test_errors_name_line_and_field(tmp_path: Path, edit, field: str, message: str) -> None:
    par = _broken(tmp_path, edit)
    with pytest.raises(InputError, match=message) as err:
        read_middlebury(tmp_path / "mb")
    assert err.value.source == str(par) and err.value.field == field


def test_unlisted_image_and_several_par_files(tmp_path: Path) -> None:
    par = _broken(tmp_path, lambda lines: None)
    write_png(tmp_path / "mb" / "extra.png", np.zeros((H, W), dtype=np.uint8))
    with pytest.raises(InputError, match=r"extra\.png has no camera") as err:
        read_middlebury(tmp_path / "mb")
    assert err.value.source == str(par)
    (tmp_path / "mb" / "other_par.txt").write_text("0\n")
    with pytest.raises(InputError, match="pass the one to use"):
        read_middlebury(tmp_path / "mb")
