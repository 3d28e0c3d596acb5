"""Chessboard calibration on the OpenCV sample photos, and turntable captures rendered with known cameras."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from strata.capture.calibrate import (
    CALIBRATION_FILE,
    Calibration,
    CalibrationConfig,
    Intrinsics,
    calibrate,
    find_corners,
    fit_turntable,
    orient_corners,
    read_intrinsics,
    render_pattern,
    write_calibration,
    write_turntable_capture,
)
from strata.capture.formats.native import read_native
from strata.core.camera import Camera, look_at
from strata.core.errors import InputError
from strata.core.images import read_image, write_png

CONFIG = CalibrationConfig(9, 6, 0.025)
K_TRUE = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
PIVOT = np.array([4.0, 2.5, 0.0]) * CONFIG.square  # the board's centre, on the turntable axis
DISTANCE = 0.35  # camera to pivot, 14 squares


def _axis(tilt_deg: float) -> np.ndarray:
    """Turntable axis in the board frame for a board tilted by ``tilt_deg`` about its x axis (z: into the table)."""
    a = math.radians(tilt_deg)
    return np.array([0.0, -math.sin(a), math.cos(a)])


def turntable_scene(folder: Path, tilt_deg: float, n: int = 10, elevation_deg: float = 50.0) -> list[Camera]:
    """Render ``n`` views of a board on a turntable, turning by 360°/n per view; return the true cameras.

    In the board frame the object stays still and the camera goes round the axis the other way.
    """
    axis = _axis(tilt_deg)
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(axis, e1)  # (e1, e2, axis) right-handed
    el = math.radians(elevation_deg)
    folder.mkdir()
    cameras = []
    for k in range(n):
        phi = -2 * math.pi * k / n
        eye = PIVOT + DISTANCE * (math.cos(el) * (math.cos(phi) * e1 + math.sin(phi) * e2) - math.sin(el) * axis)
        cam = look_at(eye, PIVOT, -axis, K_TRUE, 640, 480, f"view{k:02d}.png")
        write_png(folder / cam.name, render_pattern(CONFIG, cam, supersample=2))
        cameras.append(cam)
    return cameras


def centre_errors(calibration: Calibration, truth: list[Camera]) -> np.ndarray:
    assert [v.file for v in calibration.views] == [c.name for c in truth]
    return np.array([np.linalg.norm(c.centre - t.centre) for c, t in zip(calibration.cameras(), truth, strict=True)])


@pytest.fixture(scope="module")
def chessboard(chessboard_dir: Path) -> Calibration:
    return calibrate(chessboard_dir, CalibrationConfig(9, 6))


@pytest.fixture(scope="module")
def tilted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Camera]]:
    folder = tmp_path_factory.mktemp("turntable") / "tilted"
    return folder, turntable_scene(folder, tilt_deg=15.0)


@pytest.fixture(scope="module")
def flat(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Camera]]:
    folder = tmp_path_factory.mktemp("turntable") / "flat"
    return folder, turntable_scene(folder, tilt_deg=0.0, n=8)


def test_chessboard_rms(chessboard: Calibration) -> None:
    rms = [v.rms for v in chessboard.views]
    print(f"overall rms {chessboard.rms:.4f} px, per image {min(rms):.4f} … {max(rms):.4f} px")
    assert len(chessboard.views) == 13 and chessboard.skipped == []
    assert chessboard.rms < 0.5
    assert all(0 < r < 0.5 for r in rms)
    # every view has the same 54 corners, so the overall RMS is the quadratic mean of the per-image ones
    assert chessboard.rms == pytest.approx(math.sqrt(np.mean(np.square(rms))), rel=1e-9)
    K = chessboard.K
    assert K[0, 0] == pytest.approx(K[1, 1], rel=0.01) and abs(K[0, 2] - 319.5) < 40 and abs(K[1, 2] - 239.5) < 40
    assert max(chessboard.K_std.values()) < 0.002 * K[0, 0]
    for cam in chessboard.cameras():
        assert cam.validated("test").to_camera(np.zeros((1, 3)))[0, 2] > 0  # board origin in front


def test_result_json_round_trip(chessboard: Calibration, tmp_path: Path) -> None:
    out = write_calibration(chessboard, tmp_path / "calib.json")
    d = json.loads(out.read_text())
    assert set(d) >= {"K", "distortion", "rms", "images", "skipped", "width", "height"}
    assert [im["file"] for im in d["images"]] == [v.file for v in chessboard.views]
    v = d["images"][0]
    assert np.array(v["R"]).shape == (3, 3) and len(v["t"]) == 3 and v["rms"] == chessboard.views[0].rms
    intrinsics = read_intrinsics(out)
    np.testing.assert_array_equal(intrinsics.K, chessboard.K)
    assert (intrinsics.width, intrinsics.height) == (640, 480) and len(intrinsics.distortion) == 5
    assert list(tmp_path.iterdir()) == [out]


def test_rendered_corners_are_exact_and_oriented() -> None:
    cam = look_at(np.array([0.05, 0.0, -0.3]), PIVOT, np.array([0.0, -1.0, 0.0]), K_TRUE, 640, 480)
    img = render_pattern(CONFIG, cam)[:, :, None]
    corners = find_corners(img[:, :, 0], CONFIG)
    truth, _ = cam.project(CONFIG.object_points)
    assert np.abs(corners - truth).max() < 0.1
    np.testing.assert_array_equal(orient_corners(img[:, :, 0], corners[::-1].copy(), CONFIG), corners)


def test_fit_turntable_exact_circle() -> None:
    axis = np.array([0.0, 0.6, 0.8])
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(axis, e1)
    phi = -np.linspace(0, 2, 7)  # the camera goes round clockwise: the object turns anticlockwise
    centres = np.array([1.0, 2.0, 3.0]) + 2.5 * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    fit = fit_turntable(centres)
    np.testing.assert_allclose(fit.axis, axis, atol=1e-12)
    assert fit.radius == pytest.approx(2.5) and fit.plane_rms < 1e-12 and fit.circle_rms < 1e-12
    np.testing.assert_allclose(fit.axis_point, [1.0, 2.0, 3.0], atol=1e-12)
    assert np.dot(fit_turntable(centres[::-1]).axis, axis) == pytest.approx(-1.0)


def test_turntable_tilted_board(tilted: tuple[Path, list[Camera]], tmp_path: Path) -> None:
    folder, truth = tilted
    cal = calibrate(folder, CONFIG)
    err = centre_errors(cal, truth)
    print(f"tilted turntable: rms {cal.rms:.4f} px, fx {cal.K[0, 0]:.2f} fy {cal.K[1, 1]:.2f}, "
          f"centre error max {err.max() / DISTANCE:.2e} × distance")
    assert cal.rms < 0.1
    np.testing.assert_allclose(cal.K, K_TRUE, rtol=0.002, atol=0.5)
    assert err.max() < 0.002 * DISTANCE

    fit = write_turntable_capture(cal, tmp_path / "capture")
    axis_error = math.degrees(math.acos(min(1.0, float(fit.axis @ _axis(15.0)))))
    off_axis = np.linalg.norm(np.cross(PIVOT - fit.axis_point, fit.axis))
    print(f"axis error {axis_error:.3f}°, pivot off axis {off_axis:.2e}, radius {fit.radius:.5f}, "
          f"plane rms {fit.plane_rms:.2e}, circle rms {fit.circle_rms:.2e}")
    assert axis_error < 0.1 and off_axis < 0.002 * DISTANCE
    assert fit.radius == pytest.approx(DISTANCE * math.cos(math.radians(50.0)), rel=0.002)
    assert fit.plane_rms < 0.002 * DISTANCE and fit.circle_rms < 0.002 * DISTANCE

    capture = read_native(tmp_path / "capture")
    assert len(capture) == len(truth) and [p.name for p in capture.images] == [c.name for c in truth]
    for cam, expected in zip(capture.cameras, cal.cameras(), strict=True):
        np.testing.assert_allclose(cam.P, expected.P, rtol=1e-12)
    assert capture.image(0).shape == (480, 640, 1)
    saved = json.loads((tmp_path / "capture" / CALIBRATION_FILE).read_text())
    assert saved["turntable"]["radius"] == fit.radius and len(saved["images"]) == len(truth)


def test_flat_turntable_needs_intrinsics(flat: tuple[Path, list[Camera]]) -> None:
    folder, truth = flat
    with pytest.raises(InputError) as exc:
        calibrate(folder, CONFIG)
    assert exc.value.source == str(folder) and exc.value.field == "views"
    cal = calibrate(folder, CONFIG, Intrinsics(K_TRUE, np.zeros(5), 640, 480))
    err = centre_errors(cal, truth)
    print(f"flat turntable with given K: rms {cal.rms:.4f} px, centre error max {err.max() / DISTANCE:.2e} × distance")
    assert cal.K_std is None and err.max() < 0.002 * DISTANCE
    fit = fit_turntable(np.array([c.centre for c in cal.cameras()]))
    assert np.dot(fit.axis, [0.0, 0.0, 1.0]) > math.cos(math.radians(0.5))


def test_undistorted_images_are_written(chessboard: Calibration, tmp_path: Path) -> None:
    subset = Calibration(chessboard.config, chessboard.width, chessboard.height, chessboard.K, chessboard.distortion,
                         chessboard.rms, chessboard.views[:3], chessboard.images[:3])
    write_turntable_capture(subset, tmp_path / "capture")
    capture = read_native(tmp_path / "capture")
    written = capture.image(0).astype(float)
    original = read_image(chessboard.images[0]).astype(float)
    assert written.shape == original.shape and np.abs(written - original).mean() > 1.0  # resampled, not copied
    # the undistorted view's corners fit the pinhole camera far better than the original's
    corners = find_corners(capture.image(0)[:, :, 0], chessboard.config)
    uv, _ = capture.cameras[0].project(chessboard.config.object_points)
    assert np.sqrt(np.mean(np.sum((corners - uv) ** 2, axis=1))) < 2 * chessboard.views[0].rms + 0.1


def test_symmetric_board_refused_for_turntable(tmp_path: Path) -> None:
    cal = Calibration(CalibrationConfig(8, 6), 640, 480, K_TRUE, np.zeros(5), 0.0, [], [])
    with pytest.raises(InputError, match="180"):
        write_turntable_capture(cal, tmp_path / "capture")
    assert not (tmp_path / "capture").exists()


def test_refuses_to_replace_other_folders(chessboard: Calibration, tmp_path: Path) -> None:
    (tmp_path / "precious").mkdir()
    (tmp_path / "precious" / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="refusing"):
        write_turntable_capture(chessboard, tmp_path / "precious")
    assert (tmp_path / "precious" / "notes.txt").read_text() == "keep me"
