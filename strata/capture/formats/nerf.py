"""The NeRF / nerfstudio / instant-ngp layout: a ``transforms*.json`` beside (or above) the images.

Which file: ``transforms.json``, else ``transforms_train.json``, else the folder's only ``transforms*.json``
(or the file passed directly). It holds ``frames``, each with a ``file_path`` (relative to the JSON's folder;
when it has no extension, ``.png`` is tried first, then the other image suffixes) and a 4×4 (or 3×4)
``transform_matrix`` M = [[A, C], [0, 1]]: camera-to-world in the OpenGL/Blender camera convention (x right,
y up, the camera looking down -z). Intrinsics are read from the frame, else from the top level (a frame's
key overrides the top-level one of the same name).

Conversion to Strata's OpenCV camera (x right, y down, z forward; x_c = R X + t):

* axes: the OpenCV camera axes are the OpenGL ones with y and z negated, so the OpenCV camera-to-world
  rotation is A_cv = A · diag(1, -1, -1); then R = A_cvᵀ and t = -R C (C, the camera centre, is unchanged).
  A is checked to be a rotation (|AAᵀ - I| ≤ 1e-5, det > 0) and snapped to the nearest one (SVD), since
  files store it in float32.
* image size: ``w``, ``h``, else the image's header.
* focal length: ``fl_x`` (pixels), else from the horizontal field of view, f_x = (w / 2) / tan(camera_angle_x / 2);
  ``fl_y``, else f_y = (h / 2) / tan(camera_angle_y / 2), else f_y = f_x (square pixels).
* principal point: these tools put pixel centres at half-integers (nerfstudio casts rays through
  (i + 0.5, j + 0.5); Blender's sensor spans [0, w] × [0, h]), whereas Strata puts pixel (0, 0)'s centre at
  (0, 0). So c_x = cx - 0.5 and c_y = cy - 0.5 when ``cx``, ``cy`` are given, else the image centre,
  c_x = (w - 1) / 2, c_y = (h - 1) / 2 — exact for Blender renders such as NeRF synthetic. (The original NeRF
  code casts rays through integer pixel coordinates with the centre at w / 2, half a pixel off its own
  renders; we follow the renders.)

Lens distortion (nonzero ``k1 k2 k3 k4 p1 p2``) and camera models other than ``OPENCV``, ``PINHOLE`` and
``SIMPLE_PINHOLE`` are rejected: undistort first. The layout has no mask files (nerfstudio's ``mask_path``
marks pixels to ignore in training, not the object, and is not read), so ``Capture.masks`` is None and
silhouettes come from the images' alpha channel where they have one (NeRF synthetic's RGBA renders).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from strata.capture.capture import Capture
from strata.core import fields
from strata.core.camera import ORTHONORMAL_TOLERANCE, Camera, rotation_error
from strata.core.errors import InputError
from strata.core.images import IMAGE_SUFFIXES, image_size
from strata.core.jsonio import read_json

PREFERRED = ("transforms.json", "transforms_train.json")
PINHOLE_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")
DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")
GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def transforms_files(folder: Path) -> list[Path]:
    """The ``transforms*.json`` files in a folder, sorted by name."""
    return sorted(p for p in folder.glob("transforms*.json") if p.is_file())


def find_transforms(path: Path) -> Path:
    """``path`` itself if it is a file, else the folder's preferred ``transforms*.json``."""
    if path.is_file():
        return path
    for name in PREFERRED:
        if (path / name).is_file():
            return path / name
    found = transforms_files(path)
    if not found:
        raise InputError(path, "transforms*.json", "no NeRF camera file in this folder")
    if len(found) > 1:
        raise InputError(path, "transforms*.json", f"{len(found)} camera files ({', '.join(p.name for p in found)})"
                         ": pass the one to use")
    return found[0]


def read_nerf(path: str | os.PathLike) -> Capture:
    """Read a NeRF/nerfstudio folder (or one ``transforms*.json``) into a :class:`Capture` without masks."""
    source = find_transforms(Path(path))
    doc = read_json(source)
    if not isinstance(doc, dict):
        raise InputError(source, "JSON", "expected an object with 'frames'")
    frames = doc.get("frames")
    if not isinstance(frames, list) or not frames:
        raise InputError(source, "frames", "missing or empty: expected a list of frames")
    images, cameras = [], []
    for i, frame in enumerate(frames):
        if not isinstance(frame, dict):
            raise InputError(source, f"frames[{i}]", "expected an object")
        image = _frame_image(source, frame, i)
        where = f"frames[{i}] ({frame['file_path']})"
        K, width, height = _intrinsics(source, doc, frame, where, image)
        R, t = _pose(source, frame, where)
        cameras.append(Camera(K, R, t, width, height, where).validated(str(source)).with_name(image.name))
        images.append(image)
    return Capture(images, cameras, None, None, str(source))


def _frame_image(source: Path, frame: dict[str, Any], i: int) -> Path:
    file_path = frame.get("file_path")
    if not isinstance(file_path, str) or not file_path:
        raise InputError(source, f"frames[{i}].file_path", "missing: expected the image's path")
    image = source.parent / file_path
    if image.is_file():
        return image
    for suffix in (".png", *IMAGE_SUFFIXES):
        candidate = image.with_name(image.name + suffix)
        if candidate.is_file():
            return candidate
    raise InputError(source, f"frames[{i}].file_path", f"no such image: {image} (with or without an image suffix)")


def _intrinsics(source: Path, doc: dict[str, Any], frame: dict[str, Any], where: str,
                image: Path) -> tuple[np.ndarray, int, int]:
    def field(key: str) -> str:
        return f"{where}.{key}" if key in frame else key

    def get(key: str, positive: bool = False) -> float | None:
        value = frame.get(key, doc.get(key))
        return None if value is None else fields.number(value, source, field(key), positive=positive)

    model = frame.get("camera_model", doc.get("camera_model", "PINHOLE"))
    if model not in PINHOLE_MODELS:
        raise InputError(source, field("camera_model"),
                         f"{model!r} is not a pinhole model ({', '.join(PINHOLE_MODELS)}): undistort the images first")
    for key in DISTORTION_KEYS:
        if get(key):
            raise InputError(source, field(key), "lens distortion is not supported: undistort the images first "
                             "(e.g. colmap image_undistorter) and set it to 0")
    w, h = (frame.get(key, doc.get(key)) for key in ("w", "h"))
    if w is None or h is None:
        width, height = image_size(image)
    else:
        width, height = (fields.integer(v, source, field(key), minimum=1) for key, v in (("w", w), ("h", h)))
    fx, fy = get("fl_x", positive=True), get("fl_y", positive=True)
    if fx is None:
        fx = _focal_from_angle(source, field("camera_angle_x"), get("camera_angle_x"), width, "fl_x")
    if fy is None:
        angle_y = get("camera_angle_y")
        fy = fx if angle_y is None else _focal_from_angle(source, field("camera_angle_y"), angle_y, height, "fl_y")
    cx, cy = get("cx"), get("cy")
    cx = (width - 1) / 2 if cx is None else cx - 0.5
    cy = (height - 1) / 2 if cy is None else cy - 0.5
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), width, height


def _focal_from_angle(source: Path, field: str, angle: float | None, size: int, focal_key: str) -> float:
    if angle is None:
        raise InputError(source, focal_key, f"missing: no focal length (need {focal_key} or {field})")
    if not 0 < angle < math.pi:
        raise InputError(source, field, f"field of view must lie in (0, π) radians, got {angle!r}")
    return 0.5 * size / math.tan(0.5 * angle)


def _pose(source: Path, frame: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray]:
    field = f"{where}.transform_matrix"
    M = fields.numbers(frame.get("transform_matrix", fields.MISSING), source, field, (None, None))
    if M.shape not in ((4, 4), (3, 4)):
        raise InputError(source, field, f"expected a 4×4 matrix, got shape {M.shape}")
    if M.shape == (4, 4) and np.abs(M[3] - [0.0, 0.0, 0.0, 1.0]).max() > ORTHONORMAL_TOLERANCE:
        raise InputError(source, field, f"last row must be (0, 0, 0, 1), got {M[3].tolist()}")
    A, centre = M[:3, :3], M[:3, 3]
    err, det = rotation_error(A)
    if err > ORTHONORMAL_TOLERANCE or det <= 0:
        raise InputError(source, field, f"rotation part is not a rotation (|AAᵀ - I| = {err:.2g}, "
                         f"det = {det:.3f}): scaled or mirrored poses are not supported")
    U, _, Vt = np.linalg.svd(A)
    R = (U @ Vt @ GL_TO_CV).T
    return R, -R @ centre
