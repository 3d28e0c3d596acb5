"""The COLMAP text model: ``cameras.txt`` + ``images.txt`` with the photos in ``images/``.

The model files are looked for in the folder itself, then ``sparse/0/``, then ``sparse/``; the photos in the
folder's ``images/``. (Binary models, ``cameras.bin``, are not read: convert them with ``colmap
model_converter --output_type TXT``.) Lines starting with ``#`` are comments.

``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`` with, per model,

==============  ==============================  ============================
model           params                          K
==============  ==============================  ============================
SIMPLE_PINHOLE  f cx cy                         f_x = f_y = f
PINHOLE         fx fy cx cy
SIMPLE_RADIAL   f cx cy k                       only if k = 0
RADIAL          f cx cy k1 k2                   only if k1 = k2 = 0
OPENCV          fx fy cx cy k1 k2 p1 p2         only if k1 = k2 = p1 = p2 = 0
==============  ==============================  ============================

Strata's cameras have no lens distortion, so a nonzero distortion coefficient (or any other model) is an
error asking to undistort first (``colmap image_undistorter`` writes a PINHOLE model). COLMAP puts the
centre of the top-left pixel at (0.5, 0.5) and Strata at (0, 0), so the principal point is c = (cx - 0.5,
cy - 0.5); focal lengths are unchanged.

``images.txt``: two lines per image, ``IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`` and then its 2D points
(possibly an empty line, and not read). The unit Hamilton quaternion q = (w, x, y, z) and T are the
world-to-camera transform in the same axes as OpenCV (x right, y down, z forward), which is Strata's
x_c = R X + t directly:

    R = [[1 - 2(y² + z²), 2(xy - wz),     2(xz + wy)],
         [2(xy + wz),     1 - 2(x² + z²), 2(yz - wx)],
         [2(xz - wy),     2(yz + wx),     1 - 2(x² + y²)]],   t = T,

after normalising q (any nonzero multiple of q is the same rotation). Views are sorted by NAME (which may
contain subfolders of ``images/``). Every image under ``images/`` must be registered in ``images.txt``.
Errors name the file and ``line N (NAME).FIELD``, N counting the file's lines from 1.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strata.capture.capture import Capture
from strata.capture.formats.native import check_one_to_one
from strata.core.camera import Camera
from strata.core.errors import InputError

MODEL_DIRS = (".", "sparse/0", "sparse")
# model → (parameter names, indices of the distortion coefficients that must be zero)
MODELS: dict[str, tuple[tuple[str, ...], tuple[int, ...]]] = {
    "SIMPLE_PINHOLE": (("f", "cx", "cy"), ()),
    "PINHOLE": (("fx", "fy", "cx", "cy"), ()),
    "SIMPLE_RADIAL": (("f", "cx", "cy", "k"), (3,)),
    "RADIAL": (("f", "cx", "cy", "k1", "k2"), (3, 4)),
    "OPENCV": (("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"), (4, 5, 6, 7)),
}


def find_model(folder: Path) -> Path | None:
    """The folder holding ``cameras.txt`` and ``images.txt``: ``folder``, ``sparse/0`` or ``sparse``."""
    for sub in MODEL_DIRS:
        d = folder / sub
        if (d / "cameras.txt").is_file() and (d / "images.txt").is_file():
            return d
    return None


def has_binary_model(folder: Path) -> bool:
    return any((folder / sub / "cameras.bin").is_file() for sub in MODEL_DIRS)


@dataclass(frozen=True)
class _Intrinsics:
    K: np.ndarray
    width: int
    height: int


def _lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, "file", f"unreadable ({exc})") from None
    return [(n, line) for n, line in enumerate(text.splitlines(), start=1) if not line.lstrip().startswith("#")]


def _floats(path: Path, field: str, tokens: list[str]) -> np.ndarray:
    try:
        values = np.array([float(v) for v in tokens])
    except ValueError as exc:
        raise InputError(path, field, f"not a number ({exc})") from None
    if not np.all(np.isfinite(values)):
        raise InputError(path, field, "contains a non-finite number")
    return values


def _whole(path: Path, field: str, token: str) -> int:
    if not token.isdecimal():
        raise InputError(path, field, f"expected a whole number, got {token!r}")
    return int(token)


def read_cameras_txt(path: Path) -> dict[int, _Intrinsics]:
    cameras: dict[int, _Intrinsics] = {}
    for n, line in _lines(path):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) < 4:
            raise InputError(path, f"line {n}", "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...")
        camera_id = _whole(path, f"line {n}.CAMERA_ID", tokens[0])
        where = f"line {n} (camera {camera_id})"
        model = tokens[1]
        if model not in MODELS:
            raise InputError(path, f"{where}.MODEL", f"{model} is not supported ({', '.join(MODELS)} only): "
                             "undistort with colmap image_undistorter and import its output")
        names, distortion = MODELS[model]
        width, height = (_whole(path, f"{where}.{key}", tok) for key, tok in zip(("WIDTH", "HEIGHT"), tokens[2:4],
                                                                                  strict=True))
        params = _floats(path, f"{where}.PARAMS", tokens[4:])
        if len(params) != len(names):
            raise InputError(path, f"{where}.PARAMS", f"{model} takes {len(names)} parameters ({' '.join(names)}), "
                             f"got {len(params)}")
        if np.any(params[list(distortion)] != 0):
            coeffs = ", ".join(f"{names[i]} = {params[i]:g}" for i in distortion)
            raise InputError(path, f"{where}.PARAMS", f"lens distortion ({coeffs}) is not supported: undistort "
                             "with colmap image_undistorter and import its output")
        if names[0] == "f":
            fx = fy = params[0]
            cx, cy = params[1:3]
        else:
            fx, fy, cx, cy = params[:4]
        if camera_id in cameras:
            raise InputError(path, f"{where}.CAMERA_ID", "defined twice")
        cameras[camera_id] = _Intrinsics(np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]]),
                                         width, height)
    if not cameras:
        raise InputError(path, "cameras", "no camera defined")
    return cameras


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of the Hamilton quaternion q = (w, x, y, z), normalised first."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def read_colmap(path: str | os.PathLike) -> Capture:
    """Read a COLMAP text model and its ``images/`` into a :class:`Capture` without masks."""
    folder = Path(path)
    model = find_model(folder)
    if model is None:
        raise InputError(folder, "cameras.txt", "no COLMAP text model (cameras.txt + images.txt) in "
                         f"{', '.join(MODEL_DIRS)}")
    image_dir = folder / "images"
    if not image_dir.is_dir():
        raise InputError(folder, "images/", "a COLMAP folder keeps its photos in images/")
    intrinsics = read_cameras_txt(model / "cameras.txt")
    source = model / "images.txt"
    lines = _lines(source)
    while lines and not lines[-1][1].strip():
        lines.pop()
    views: dict[str, Camera] = {}
    for (n, line), (n_points, points) in zip(lines[::2], [*lines[1::2], (0, "")], strict=False):
        if len(points.split()) % 3:
            raise InputError(source, f"line {n_points}", "expected the 2D points (X Y POINT3D_ID triples) of the "
                             "image on the line above: images.txt has two lines per image")
        tokens = line.split(maxsplit=9)
        if len(tokens) < 10:
            raise InputError(source, f"line {n}", "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME "
                             "(then one line of 2D points)")
        name = tokens[9].strip()
        where = f"line {n} ({name})"
        q = _floats(source, f"{where}.QW QX QY QZ", tokens[1:5])
        if not np.linalg.norm(q) > 0:
            raise InputError(source, f"{where}.QW QX QY QZ", "the zero quaternion is not a rotation")
        t = _floats(source, f"{where}.TX TY TZ", tokens[5:8])
        camera_id = _whole(source, f"{where}.CAMERA_ID", tokens[8])
        if camera_id not in intrinsics:
            raise InputError(source, f"{where}.CAMERA_ID", f"camera {camera_id} is not in {model / 'cameras.txt'}")
        if name in views:
            raise InputError(source, f"{where}.NAME", "registered twice")
        if not (image_dir / name).is_file():
            raise InputError(source, f"{where}.NAME", f"no such image in {image_dir}")
        cam = intrinsics[camera_id]
        views[name] = Camera(cam.K, quaternion_to_rotation(q), t, cam.width, cam.height, where).validated(
            str(source)).with_name(name)
    if not views:
        raise InputError(source, "images", "no image registered")
    names = sorted(views)
    images = [image_dir / name for name in names]
    check_one_to_one(image_dir, images, source, recursive=True)
    return Capture(images, [views[name] for name in names], None, None, str(source))
