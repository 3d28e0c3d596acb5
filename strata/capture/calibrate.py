"""Camera calibration from a chessboard, and turntable capture: each view's camera in the object's frame.

Thesis §6.1.2: the object stands on a turntable in front of a fixed camera, and a calibration pattern that
turns with it gives the camera's position and orientation relative to the object in every view.

**Board frame.** A chessboard with ``cols × rows`` inner corners and square size ``s`` defines the frame:
corner (i, j) (column i, row j) is ``X_ij = (i s, j s, 0)``, x along the columns, y along the rows, z = x × y
pointing away from the camera. Corners are numbered row by row, as OpenCV's detectors do. When ``cols +
rows`` is odd the board looks different turned by 180°, so the order is fixed by the squares' colours: the
square between corners (0,0) and (1,1) is the light one (the order ``findChessboardCornersSB`` returns); a
detection numbered the other way round is reversed. With ``cols + rows`` even the board is symmetric and
the order is whatever the detector gave, so turntable mode refuses such a board.

**Model.** A board point maps to the camera by ``x_c = R_i X + t_i`` — solvePnP's convention and Strata's
world → camera convention — and to pixels by the pinhole ``u ~ K x_c`` after OpenCV's lens distortion of
the normalised point (coefficients ``k1 k2 p1 p2 k3 …``). Pixel centres are at integer coordinates, as in
the rest of Strata. ``cv2.calibrateCameraExtended`` estimates K (with standard deviations), the
distortion and every ``(R_i, t_i)`` (Zhang's method followed by Levenberg–Marquardt). Corners are found
by ``findChessboardCornersSB`` and refined by ``cornerSubPix`` with a window smaller than the corner
spacing, which on sharp synthetic views brings the corner error from about 0.1 px down to 0.03 px and the
OpenCV sample photos' RMS from 0.26 to 0.18 px.

**Error.** With ``û_ij`` the projection of ``X_ij`` under view i's parameters and ``u_ij`` the detected
corner, view i's reprojection RMS is ``sqrt(mean_j |û_ij − u_ij|²)`` and the overall RMS is
``sqrt(Σ_ij |û_ij − u_ij|² / Σ_i n_i)`` (the number OpenCV returns).

**Degenerate views.** The views must also *determine* K (Zhang: each view's homography gives two
constraints on K, and views of one plane give the same two). A board lying flat on a turntable before a
fixed camera only moves within one plane, so K is unobservable however low the RMS; on such views OpenCV
returns a focal length off by tens of percent, with small reported standard deviations because the
distortion terms absorb the error. Calibration therefore fails when the board normals ``R_i e_z`` of all
views lie within ``min_tilt_deg`` (10°) of each other: on synthetic 8-view turntables a 6° range still
leaves the focal length 2 % and the camera centres 3 % off, 30° brings both under 0.1 %. For a flat board,
calibrate K from views that tilt the board and pass it in; then only the poses are fitted.

**Distortion.** Strata's :class:`Camera` is an exact pinhole. Distortion is estimated and reported, and
turntable mode writes *undistorted* images (``cv2.undistort`` onto the same K), so the written cameras
``K [R_i | t_i]`` are exact for the written pixels.

**Turntable.** The board turns with the object, so the board frame is the object frame and view i's camera
in it is ``[R_i | t_i]``, centre ``C_i = −R_iᵀ t_i``. The centres of one ring lie on a circle about the
turntable axis: the plane through them (least squares, by SVD) has the axis as its normal, a circle fitted
in that plane (algebraic least squares) gives the axis point and the radius. The axis is oriented so that
the object turns right-handedly about it from each view to the next (file-name order). The RMS distances of
the centres from the plane and from the circle are a sanity check: they are small only if the board stayed
put on the turntable and the detections are good.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from strata.capture.capture import Capture
from strata.capture.formats.native import write_native
from strata.core import fields
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import list_images, read_image, write_png
from strata.core.jsonio import read_json
from strata.core.outputs import FOLDER, atomic_path, replace_refusal

MIN_VIEWS = 3
CALIBRATION_FILE = "calibration.json"
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
_DISTORTION_LENGTHS = (4, 5, 8, 12, 14)


@dataclass(frozen=True)
class CalibrationConfig:
    """The pattern (``kind``, inner corners ``cols × rows``, ``square`` size in the user's unit) and flags.

    ``calib_flags`` go to ``cv2.calibrateCameraExtended`` (e.g. ``cv2.CALIB_FIX_K3``), ``detect_flags`` to
    ``cv2.findChessboardCornersSB``; calibration fails when the largest angle between two views' board
    normals (camera frame) is below ``min_tilt_deg``, as such views do not determine the intrinsics.
    """

    cols: int = 9
    rows: int = 6
    square: float = 1.0
    kind: str = "chessboard"
    calib_flags: int = 0
    detect_flags: int = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    min_tilt_deg: float = 10.0

    def __post_init__(self) -> None:
        if self.kind != "chessboard":
            raise InputError("pattern", "kind", f"unknown pattern kind {self.kind!r} (supported: chessboard)")
        if self.cols < 3 or self.rows < 3:
            raise InputError("pattern", "size", f"{self.cols}×{self.rows}: need at least 3×3 inner corners")
        if not (math.isfinite(self.square) and self.square > 0):
            raise InputError("pattern", "square", f"square size must be a positive number, got {self.square}")

    @property
    def object_points(self) -> np.ndarray:
        """Board corners ``(i s, j s, 0)`` in detection order (row by row), float64 (cols·rows, 3)."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square

    @property
    def oriented(self) -> bool:
        """Whether the board's corner numbering is fixed by its colours (it differs from itself turned 180°)."""
        return (self.cols + self.rows) % 2 == 1

    def describe(self) -> str:
        return f"{self.cols}×{self.rows} {self.kind}"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "cols": self.cols, "rows": self.rows, "square": self.square}


@dataclass(frozen=True)
class ViewPose:
    """One view's board pose ``x_c = R X + t`` and its reprojection RMS in pixels."""

    file: str
    rms: float
    R: np.ndarray
    t: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "rms": self.rms, "R": self.R.tolist(), "t": self.t.tolist()}


@dataclass(frozen=True)
class TurntableFit:
    """Turntable axis (unit ``axis`` through ``axis_point``, board frame), circle ``radius`` and residuals."""

    axis: np.ndarray
    axis_point: np.ndarray
    radius: float
    plane_rms: float
    circle_rms: float

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis.tolist(), "axis_point": self.axis_point.tolist(), "radius": self.radius,
                "plane_rms": self.plane_rms, "circle_rms": self.circle_rms}


@dataclass(frozen=True)
class Intrinsics:
    """A calibrated camera's ``K``, OpenCV ``distortion`` coefficients and the image size they hold for."""

    K: np.ndarray
    distortion: np.ndarray
    width: int
    height: int


@dataclass
class Calibration:
    """Intrinsics, distortion and per-view board poses; ``K_std`` is None when K was given, not fitted."""

    config: CalibrationConfig
    width: int
    height: int
    K: np.ndarray
    distortion: np.ndarray
    rms: float
    views: list[ViewPose]
    images: list[Path]
    skipped: list[str] = field(default_factory=list)
    K_std: dict[str, float] | None = None

    def cameras(self) -> list[Camera]:
        """Each view's pinhole camera in the board frame, exact for the undistorted image."""
        return [Camera(self.K, v.R, v.t, self.width, self.height, v.file) for v in self.views]

    def to_dict(self) -> dict[str, Any]:
        return {"pattern": self.config.to_dict(), "width": self.width, "height": self.height,
                "K": self.K.tolist(), "distortion": self.distortion.tolist(), "K_std": self.K_std,
                "rms": self.rms, "images": [v.to_dict() for v in self.views], "skipped": self.skipped}


# -- detection -------------------------------------------------------------------------------------------


def to_gray(pixels: np.ndarray) -> np.ndarray:
    """uint8 H×W×C (C in 1, 3, 4) → H×W grayscale."""
    if pixels.shape[2] == 1:
        return pixels[:, :, 0]
    return cv2.cvtColor(pixels, cv2.COLOR_RGB2GRAY if pixels.shape[2] == 3 else cv2.COLOR_RGBA2GRAY)


def _square_brightness(gray: np.ndarray, H: np.ndarray, x: float, y: float) -> float:
    """Mean gray level of a 3×3 patch around the image of board point (x, y) under homography H."""
    u, v = cv2.perspectiveTransform(np.array([[[x, y]]], dtype=np.float64), H)[0, 0]
    c = min(max(round(u), 1), gray.shape[1] - 2)
    r = min(max(round(v), 1), gray.shape[0] - 2)
    return float(gray[r - 1:r + 2, c - 1:c + 2].mean())


def orient_corners(gray: np.ndarray, corners: np.ndarray, config: CalibrationConfig) -> np.ndarray:
    """Reverse the numbering of detected corners (n, 2) if the square at corner (0,0) is the dark one.

    Only meaningful for oriented boards (``cols + rows`` odd): there the square between corners (0,0) and
    (1,1) and the one between the last two diagonal corners have opposite colours.
    """
    if not config.oriented:
        return corners
    s = config.square
    H, _ = cv2.findHomography(config.object_points[:, :2], corners)
    first = _square_brightness(gray, H, 0.5 * s, 0.5 * s)
    last = _square_brightness(gray, H, (config.cols - 1.5) * s, (config.rows - 1.5) * s)
    return corners if first >= last else corners[::-1].copy()


def find_corners(gray: np.ndarray, config: CalibrationConfig) -> np.ndarray | None:
    """Sub-pixel chessboard corners (cols·rows, 2) in board order, or None when the pattern is not found."""
    found, corners = cv2.findChessboardCornersSB(gray, (config.cols, config.rows), flags=config.detect_flags)
    if not found:
        return None
    corners = corners.reshape(-1, 2).astype(np.float32)
    grid = corners.reshape(config.rows, config.cols, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=1), axis=2).min())
    half = int(np.clip(0.35 * spacing, 2, 11))  # the search window must not reach the neighbouring corners
    corners = cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2), (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return orient_corners(gray, corners.reshape(-1, 2).astype(np.float64), config)


# -- calibration -----------------------------------------------------------------------------------------


def _rms(residuals: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=-1))))


def tilt_range(normals: np.ndarray) -> float:
    """Largest angle in degrees between any two of the board normals (n, 3) (unit, camera frame)."""
    return math.degrees(math.acos(float(np.clip((normals @ normals.T).min(), -1.0, 1.0))))


def calibrate(folder: str | os.PathLike, config: CalibrationConfig, intrinsics: Intrinsics | None = None,
              progress: Callable[[Sequence[Path]], Iterable[Path]] | None = None) -> Calibration:
    """Detect the pattern in every image of ``folder`` and calibrate.

    Given ``intrinsics``, only the board poses are estimated (IPPE + LM refinement), for views that cannot
    determine K themselves. ``progress`` wraps the image list (e.g. with tqdm).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "images", "not a folder")
    paths = list_images(folder)
    if not paths:
        raise InputError(folder, "images", "no image files in this folder")
    size = None if intrinsics is None else (intrinsics.width, intrinsics.height)
    found: list[tuple[Path, np.ndarray]] = []
    skipped: list[str] = []
    for path in (progress or list)(paths):
        gray = to_gray(read_image(path))
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif (gray.shape[1], gray.shape[0]) != size:
            first = "the intrinsics are for" if intrinsics is not None else "the first image is"
            raise InputError(path, "image size", f"is {gray.shape[1]}×{gray.shape[0]}, {first} "
                             f"{size[0]}×{size[1]}: one calibration needs one camera")
        corners = find_corners(gray, config)
        if corners is None:
            skipped.append(path.name)
        else:
            found.append((path, corners))
    if len(found) < MIN_VIEWS:
        raise InputError(folder, "pattern", f"a {config.describe()} was found in {len(found)} of {len(paths)} "
                         f"images, need at least {MIN_VIEWS} (check the pattern's corner counts)")
    assert size is not None
    obj = config.object_points
    obj32 = [obj.astype(np.float32)] * len(found)
    img32 = [c.astype(np.float32).reshape(-1, 1, 2) for _, c in found]
    K_std = None
    if intrinsics is None:
        _, K, dist, rvecs, tvecs, std, _, _ = cv2.calibrateCameraExtended(
            obj32, img32, size, None, None, flags=config.calib_flags)
        K_std = {name: float(v) for name, v in zip(("fx", "fy", "cx", "cy"), std.ravel()[:4], strict=True)}
        tilt = tilt_range(np.array([cv2.Rodrigues(r)[0][:, 2] for r in rvecs]))
        if tilt < config.min_tilt_deg:
            raise InputError(folder, "views", f"the board's tilt to the camera varies by only {tilt:.1f}° over the "
                             f"views, need {config.min_tilt_deg:g}° to determine the camera intrinsics; for a "
                             "board lying flat on a turntable, calibrate from tilted views first and pass that "
                             "result with --intrinsics")
    else:
        K, dist = intrinsics.K, intrinsics.distortion
        rvecs, tvecs = [], []
        for o, u in zip(obj32, img32, strict=True):
            _, rvec, tvec = cv2.solvePnP(o, u, K, dist, flags=cv2.SOLVEPNP_IPPE)
            rvec, tvec = cv2.solvePnPRefineLM(o, u, K, dist, rvec, tvec)
            rvecs.append(rvec)
            tvecs.append(tvec)
    views, residuals = [], []
    for (path, corners), rvec, tvec in zip(found, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        r = projected.reshape(-1, 2) - corners
        residuals.append(r)
        views.append(ViewPose(path.name, _rms(r), cv2.Rodrigues(rvec)[0], np.asarray(tvec, dtype=np.float64).ravel()))
    return Calibration(config, size[0], size[1], np.asarray(K, dtype=np.float64),
                       np.asarray(dist, dtype=np.float64).ravel(), _rms(np.concatenate(residuals)), views,
                       [p for p, _ in found], skipped, K_std)


def read_intrinsics(path: str | os.PathLike) -> Intrinsics:
    """K, distortion, width and height from a calibration JSON written by :func:`write_calibration`."""
    path = Path(path)
    d = fields.json_object(read_json(path), path, "calibration")
    K = fields.matrix(d.get("K", fields.MISSING), path, "K", (3, 3))
    dist = fields.numbers(d.get("distortion", fields.MISSING), path, "distortion", (None,))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise InputError(path, "K", "expected a 3×3 pinhole matrix with positive focal lengths")
    if len(dist) not in _DISTORTION_LENGTHS:
        raise InputError(path, "distortion", f"expected a list of {_DISTORTION_LENGTHS} OpenCV coefficients")
    width, height = (fields.integer(d.get(key, fields.MISSING), path, key, minimum=1) for key in ("width", "height"))
    return Intrinsics(K, dist, width, height)


def write_calibration(calibration: Calibration, dest: str | os.PathLike,
                      turntable: TurntableFit | None = None) -> Path:
    """Write the result JSON atomically (``turntable`` adds the axis and circle fit)."""
    d = calibration.to_dict()
    if turntable is not None:
        d["turntable"] = turntable.to_dict()
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        tmp.write_text(json.dumps(d, indent=1))
    return dest


# -- turntable -------------------------------------------------------------------------------------------


def fit_turntable(centres: np.ndarray) -> TurntableFit:
    """Fit the circle of camera centres (n, 3), in view order, about the turntable axis (module docstring)."""
    centres = np.asarray(centres, dtype=np.float64)
    mean = centres.mean(axis=0)
    _, _, Vt = np.linalg.svd(centres - mean)
    e1, e2 = Vt[0], Vt[1]
    axis = np.cross(e1, e2)  # the plane's normal, right-handed with the in-plane basis
    p = np.column_stack([(centres - mean) @ e1, (centres - mean) @ e2])
    # |p - c|² = r²  ⇔  2 p·c + (r² - |c|²) = |p|², linear in (c, r² - |c|²)
    A = np.column_stack([2 * p, np.ones(len(p))])
    (cx, cy, k), *_ = np.linalg.lstsq(A, (p ** 2).sum(axis=1), rcond=None)
    radius = math.sqrt(max(k + cx ** 2 + cy ** 2, 0.0))
    in_plane = p - [cx, cy]
    # the camera goes round the object the opposite way to the object's turn
    turn = np.sum(in_plane[:-1, 0] * in_plane[1:, 1] - in_plane[:-1, 1] * in_plane[1:, 0])
    if turn > 0:
        axis = -axis
    return TurntableFit(axis, mean + cx * e1 + cy * e2, radius,
                        float(np.sqrt(np.mean(((centres - mean) @ Vt[2]) ** 2))),
                        float(np.sqrt(np.mean((np.linalg.norm(in_plane, axis=1) - radius) ** 2))))


def undistort(pixels: np.ndarray, K: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """The image a pinhole camera with the same K would have taken (bilinear resampling), uint8 H×W×C."""
    out = cv2.undistort(pixels[:, :, 0] if pixels.shape[2] == 1 else pixels, K, distortion)
    return out.reshape(pixels.shape)


def check_turntable(config: CalibrationConfig, dest: str | os.PathLike | None = None) -> None:
    """Fail early unless the board has a frame all views share and ``dest`` (if given) may be replaced by a
    capture folder (:func:`strata.core.outputs.replace_refusal`: absent, empty, or written by strata)."""
    if not config.oriented:
        raise InputError("pattern", "size", f"{config.describe()}: with cols + rows even the board looks the "
                         "same turned 180°, so the views cannot share its frame; use e.g. 9×6")
    reason = replace_refusal(dest, FOLDER) if dest is not None else None
    if reason is not None:
        raise InputError(dest, "output", reason)


def write_turntable_capture(calibration: Calibration, dest: str | os.PathLike) -> TurntableFit:
    """Write a native capture folder of the undistorted views with their cameras in the board frame.

    The folder also holds ``calibration.json`` (the full result with the turntable fit). It appears only
    when complete; an existing ``dest`` is replaced only if it is empty or a folder strata wrote.
    """
    check_turntable(calibration.config, dest)
    dest = Path(dest)
    names = [Path(v.file).stem + ".png" for v in calibration.views]
    if len(set(names)) != len(names):
        raise InputError(calibration.images[0].parent, "images", "two images share a file stem")
    fit = fit_turntable(np.array([c.centre for c in calibration.cameras()]))
    with tempfile.TemporaryDirectory(prefix="strata-calibrate-") as staging:
        images = []
        for src, name in zip(calibration.images, names, strict=True):
            images.append(Path(staging) / name)
            write_png(images[-1], undistort(read_image(src), calibration.K, calibration.distortion))
        cameras = [cam.with_name(name) for cam, name in zip(calibration.cameras(), names, strict=True)]
        capture = Capture(images, cameras, source=str(calibration.images[0].parent))
        with atomic_path(dest) as tmp:
            write_native(capture, tmp)
            write_calibration(calibration, tmp / CALIBRATION_FILE, fit)
    return fit


# -- synthetic views -------------------------------------------------------------------------------------


def render_pattern(config: CalibrationConfig, camera: Camera, supersample: int = 3, texels: int = 16,
                   background: int = 128) -> np.ndarray:
    """Grayscale uint8 H×W view of the board (one square of white margin) through a pinhole camera.

    The square between corners (0,0) and (1,1) is light, so :func:`find_corners` numbers the corners as
    :attr:`CalibrationConfig.object_points`. A texture of ``texels`` pixels per square is warped by the
    board → image homography ``K [r1 r2 t]`` (bilinear, which smooths the edges without moving them) into an
    image ``supersample`` times larger, then box-filtered down. The board must lie in front of the camera.
    """
    f, p, s = supersample, texels, config.square
    squares = np.add.outer(np.arange(config.rows + 3), np.arange(config.cols + 3)) % 2 == 0  # light squares
    squares[[0, -1], :] = squares[:, [0, -1]] = True  # the margin
    texture = np.kron(squares, np.ones((p, p), dtype=bool)).astype(np.uint8) * 255
    # texture pixel centres are integers: board x = 0 (corner column 0) lies 2 squares in, at 2p - 0.5
    texture_to_board = np.array([[s / p, 0, (0.5 - 2 * p) * s / p], [0, s / p, (0.5 - 2 * p) * s / p], [0, 0, 1]])
    upscale = np.array([[f, 0, (f - 1) / 2], [0, f, (f - 1) / 2], [0, 0, 1]])  # pixel centres stay centred
    H = upscale @ camera.K @ np.column_stack([camera.R[:, 0], camera.R[:, 1], camera.t]) @ texture_to_board
    fine = cv2.warpPerspective(texture, H, (camera.width * f, camera.height * f), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    return cv2.resize(fine, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
