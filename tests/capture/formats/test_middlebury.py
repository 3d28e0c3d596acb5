"""Middlebury ``_par.txt``: exact round trip, the real dino ring, and errors naming line and field."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from camera_cases import assert_same_cameras, random_cameras

from strata.capture.formats.middlebury import MissingImagesWarning, read_middlebury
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
])
def test_errors_name_line_and_field(tmp_path: Path, edit, field: str, message: str) -> None:
    par = _broken(tmp_path, edit)
    with pytest.raises(InputError, match=message) as err:
        read_middlebury(tmp_path / "mb")
    assert err.value.source == str(par) and err.value.field == field


def test_views_listed_without_an_image_are_left_out_with_a_warning(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(6), [f"obj{i:04d}.png" for i in range(6)], W, H, skew=True)
    par = write_middlebury(tmp_path / "mb", cams)
    for k in (1, 4, 5):
        (tmp_path / "mb" / cams[k].name).unlink()
    with pytest.warns(MissingImagesWarning) as caught:
        capture = read_middlebury(tmp_path / "mb")
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith(str(par)) and "3 of the 6 listed views have no image" in message
    assert "obj0001.png, obj0004.png, …" in message and "reading the 3 present" in message
    assert_same_cameras([cams[k] for k in (0, 2, 3)], capture.cameras)  # each present view keeps its own camera
    assert [p.name for p in capture.images] == [cams[k].name for k in (0, 2, 3)]


def test_a_camera_file_none_of_whose_images_is_present(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(7), [f"obj{i:04d}.png" for i in range(3)], W, H, skew=True)
    par = write_middlebury(tmp_path / "mb", cams)
    for cam in cams:
        (tmp_path / "mb" / cam.name).unlink()
    with pytest.raises(InputError, match="none of the 3 listed images is in") as err:
        read_middlebury(tmp_path / "mb")
    assert err.value.source == str(par) and err.value.field == "line 2 (obj0000.png).imgname"


def test_dino47_reads_the_views_whose_images_are_present(dino47_dir: Path, tmp_path: Path, capsys) -> None:
    present = sorted(p.name for p in dino47_dir.glob("dino*.png"))
    with pytest.warns(MissingImagesWarning, match=f"{363 - len(present)} of the 363 listed views"):
        capture = read_middlebury(dino47_dir)
    assert [p.name for p in capture.images] == present and len(present) >= 47
    listed = {line.split()[0]: line.split() for line in (dino47_dir / "dino_par.txt").read_text().splitlines()[1:]}
    for cam in capture.cameras:
        np.testing.assert_array_equal(cam.t, np.array(listed[cam.name][19:22], float))  # its own line's camera
    # the dino sits where every present view looks: its bright pixels project from near the cameras' common point
    centre = np.linalg.lstsq(np.vstack([np.eye(3) - np.outer(d, d) for d in (c.R[2] for c in capture.cameras)]),
                             np.concatenate([(np.eye(3) - np.outer(c.R[2], c.R[2])) @ c.centre
                                             for c in capture.cameras]), rcond=None)[0]
    for i in (0, len(capture) // 2, len(capture) - 1):
        uv, _ = capture.cameras[i].project(centre[None])
        ys, xs = np.nonzero(capture.image(i).max(axis=2) > 0.19 * 255)
        assert np.hypot(xs.mean() - uv[0, 0], ys.mean() - uv[0, 1]) < 120, capture.cameras[i].name
    # the command line prints the warning as one line and goes on
    assert main(["import", str(dino47_dir), "-o", str(tmp_path / "native")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("strata import: warning: ") and "reading the" in err[0]
    assert len(read_native(tmp_path / "native")) == len(present)


def test_unlisted_image_and_several_par_files(tmp_path: Path) -> None:
    par = _broken(tmp_path, lambda lines: None)
    write_png(tmp_path / "mb" / "extra.png", np.zeros((H, W), dtype=np.uint8))
    with pytest.raises(InputError, match=r"extra\.png has no camera") as err:
        read_middlebury(tmp_path / "mb")
    assert err.value.source == str(par)
    (tmp_path / "mb" / "other_par.txt").write_text("0\n")
    with pytest.raises(InputError, match="pass the one to use"):
        read_middlebury(tmp_path / "mb")
