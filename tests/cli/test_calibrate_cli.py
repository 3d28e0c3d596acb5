"""`strata calibrate`: the chessboard photos end to end, a flat turntable, and bad input (one line, exit 2)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from strata.capture.calibrate import CALIBRATION_FILE, CalibrationConfig, render_pattern
from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.camera import look_at
from strata.core.images import write_png

K_TRUE = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("strata calibrate: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def flat_turntable(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[np.ndarray]]:
    """Six views of a board lying flat on a turntable, camera 40° from the axis; true centres (board frame)."""
    config = CalibrationConfig(9, 6, 0.025)
    folder = tmp_path_factory.mktemp("flat") / "views"
    folder.mkdir()
    pivot = np.array([0.1, 0.0625, 0.0])
    centres = []
    for k in range(6):
        phi = -2 * math.pi * k / 6
        eye = pivot + 0.35 * np.array([math.sin(0.7) * math.cos(phi), math.sin(0.7) * math.sin(phi), -math.cos(0.7)])
        cam = look_at(eye, pivot, np.array([0.0, 0.0, -1.0]), K_TRUE, 640, 480)
        write_png(folder / f"view{k}.png", render_pattern(config, cam))
        centres.append(cam.centre)
    return folder, centres


def test_chessboard_photos(chessboard_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "calib.json"
    assert main(["calibrate", str(chessboard_dir), "--pattern", "chessboard:9x6:0.025", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "overall rms" in stdout and all(f"left{n:02d}.jpg" in stdout for n in (1, 9, 15))
    d = json.loads(out.read_text())
    assert len(d["images"]) == 13 and d["skipped"] == [] and d["rms"] < 0.5
    assert d["pattern"]["square"] == 0.025
    # the board is held about 15 squares from the camera, so the poses come in the square's unit
    assert all(0.1 < np.linalg.norm(im["t"]) < 1.0 for im in d["images"])
    assert main(["calibrate", str(chessboard_dir), "--pattern", "chessboard:9x6", "-o", str(out)]) == 2
    assert "exists; pass --overwrite" in error_line(capsys)


def test_flat_turntable(flat_turntable: tuple[Path, list[np.ndarray]], tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    folder, centres = flat_turntable
    capture = tmp_path / "capture"
    args = ["calibrate", str(folder), "--pattern", "chessboard:9x6:0.025", "--turntable", "-o", str(capture)]
    assert main(args) == 2
    line = error_line(capsys)
    assert str(folder) in line and "views" in line and "--intrinsics" in line
    assert not capture.exists()

    intrinsics = tmp_path / "intrinsics.json"
    intrinsics.write_text(json.dumps({"K": K_TRUE.tolist(), "distortion": [0.0] * 5, "width": 640, "height": 480}))
    assert main([*args, "--intrinsics", str(intrinsics)]) == 0
    assert "turntable axis" in capsys.readouterr().out
    loaded = read_native(capture)
    assert len(loaded) == 6
    err = max(np.linalg.norm(cam.centre - c) for cam, c in zip(loaded.cameras, centres, strict=True))
    assert err < 0.001
    fit = json.loads((capture / CALIBRATION_FILE).read_text())["turntable"]
    assert fit["radius"] == pytest.approx(0.35 * math.sin(0.7), rel=0.002)
    assert np.dot(fit["axis"], [0.0, 0.0, 1.0]) > math.cos(math.radians(0.5))

    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"K": K_TRUE.tolist(), "distortion": [0.0] * 5, "width": 800, "height": 600}))
    assert main([*args, "--force", "--intrinsics", str(wrong)]) == 2
    assert "image size" in error_line(capsys)
    assert len(read_native(capture)) == 6  # the earlier capture is untouched


def test_no_images(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    out = tmp_path / "out.json"
    assert main(["calibrate", str(tmp_path / "empty"), "--pattern", "chessboard:9x6", "-o", str(out)]) == 2
    line = error_line(capsys)
    assert str(tmp_path / "empty") in line and "images" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


def test_images_without_pattern(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "noise"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for k in range(3):
        write_png(folder / f"n{k}.png", rng.integers(0, 256, (120, 160), dtype=np.uint8))
    out = tmp_path / "capture"
    assert main(["calibrate", str(folder), "--pattern", "chessboard:9x6", "--turntable", "-o", str(out)]) == 2
    line = error_line(capsys)
    assert str(folder) in line and "pattern" in line and "0 of 3" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noise"]


@pytest.mark.parametrize("pattern", ["chessboard:9", "chessboard", "circles:9x6", "chessboard:9x6:abc",
                                     "chessboard:2x6", "chessboard:9x6:-1", "chessboard:9x6:0.02:x"])
def test_malformed_pattern(pattern: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.json"
    assert main(["calibrate", str(tmp_path), "--pattern", pattern, "-o", str(out)]) == 2
    line = error_line(capsys)
    assert "--pattern" in line and repr(pattern) in line
    assert not out.exists()


def test_turntable_needs_output_and_an_oriented_board(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(tmp_path), "--pattern", "chessboard:9x6", "--turntable"]) == 2
    assert "-o" in error_line(capsys)
    assert main(["calibrate", str(tmp_path), "--pattern", "chessboard:8x6", "--turntable", "-o",
                 str(tmp_path / "cap")]) == 2
    assert "180°" in error_line(capsys)
