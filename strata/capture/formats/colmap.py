"""The COLMAP text model: ``cameras.txt`` + ``images.txt`` with the photos in ``images/``.

The model files are looked for in the folder itself, then ``sparse/0/``, then ``sparse/``; the photos in the
folder's ``images/``. (Binary models, ``cameras.bin``, are not read: convert them with ``colmap
model_converter --output_type TXT``.) Lines starting with ``#`` are comments.

``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`` with, per model,

==============  ==============================  ============================
model           params                          distortion-free if
==============  ==============================  ============================
SIMPLE_PINHOLE  f cx cy                         always (f_x = f_y = f)
PINHOLE         fx fy cx cy                     always
SIMPLE_RADIAL   f cx cy k                       k = 0
RADIAL          f cx cy k1 k2                   k1 = k2 = 0
OPENCV          fx fy cx cy k1 k2 p1 p2         k1 = k2 = p1 = p2 = 0
==============  ==============================  ============================

and any other model pycolmap knows (FULL_OPENCV, OPENCV_FISHEYE, …; its parameters as pycolmap lists them),
which always counts as distorted. Strata's cameras have no lens distortion, so :func:`read_colmap` (what every
command reads) refuses a distorted camera, pointing at ``strata import``; :func:`undistort_colmap` (what
``strata import`` reads) undistorts those views through pycolmap instead
(:func:`strata.capture.colmap_cameras.undistorted`: COLMAP's undistorted PINHOLE camera, the photo remapped
bilinearly, an alpha channel remapped by nearest neighbour so that it stays a binary mask). COLMAP puts the
centre of the top-left pixel at (0.5, 0.5) and Strata at (0, 0), so the principal point is c = (cx - 0.5,
cy - 0.5); focal lengths are unchanged. Undistorted cameras get the same shift
(:func:`strata.capture.colmap_cameras.pinhole_camera`).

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
from typing import TYPE_CHECKING

import numpy as np

from strata.capture.capture import Capture
from strata.capture.colmap_cameras import import_pycolmap, pinhole_camera, undistorted
from strata.capture.formats.native import check_one_to_one
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import alpha_mask, read_image, write_png

if TYPE_CHECKING:
    import pycolmap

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
class ColmapCamera:
    """One camera of ``cameras.txt`` as COLMAP has it (its pixel convention), and where it was read."""

    model: str
    width: int
    height: int
    params: np.ndarray
    source: Path
    where: str  # "line N (camera ID)", for errors

    @property
    def distortion(self) -> str | None:
        """The nonzero distortion, in words (``k = -0.05``), or None for a pinhole."""
        if self.model not in MODELS:
            return f"the {self.model} model"
        names, distortion = MODELS[self.model]
        if not np.any(self.params[list(distortion)] != 0):
            return None
        return ", ".join(f"{names[i]} = {self.params[i]:g}" for i in distortion)

    @property
    def K(self) -> np.ndarray:
        """Strata's intrinsics of a distortion-free camera (pixel centres moved from 0.5 to 0)."""
        fx, fy, cx, cy = self.params[[0, 0, 1, 2]] if MODELS[self.model][0][0] == "f" else self.params[:4]
        return np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class _View:
    name: str
    R: np.ndarray
    t: np.ndarray
    camera: ColmapCamera
    where: str  # "line N (NAME)"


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


def _parameter_names(path: Path, field: str, model: str) -> tuple[str, ...]:
    """The model's parameters: from :data:`MODELS`, else from pycolmap (only asked for a model it lists)."""
    if model in MODELS:
        return MODELS[model][0]
    try:
        pycolmap = import_pycolmap()
    except InputError:
        raise InputError(path, field, f"{model} is not one of {', '.join(MODELS)}; other COLMAP models are read "
                         "through pycolmap, which is not installed (pip install pycolmap==4.2.1)") from None
    if model == "INVALID" or model not in pycolmap.CameraModelId.__members__:
        raise InputError(path, field, f"{model} is not a COLMAP camera model ({', '.join(MODELS)}, or another "
                         "that pycolmap knows)")
    info = pycolmap.Camera(model=model, width=1, height=1, params=[]).params_info
    return tuple(name.strip() for name in info.split(","))


def read_cameras_txt(path: Path) -> dict[int, ColmapCamera]:
    cameras: dict[int, ColmapCamera] = {}
    for n, line in _lines(path):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) < 4:
            raise InputError(path, f"line {n}", "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...")
        camera_id = _whole(path, f"line {n}.CAMERA_ID", tokens[0])
        where = f"line {n} (camera {camera_id})"
        model = tokens[1]
        names = _parameter_names(path, f"{where}.MODEL", model)
        width, height = (_whole(path, f"{where}.{key}", tok) for key, tok in zip(("WIDTH", "HEIGHT"), tokens[2:4],
                                                                                  strict=True))
        params = _floats(path, f"{where}.PARAMS", tokens[4:])
        if len(params) != len(names):
            raise InputError(path, f"{where}.PARAMS", f"{model} takes {len(names)} parameters ({' '.join(names)}), "
                             f"got {len(params)}")
        if camera_id in cameras:
            raise InputError(path, f"{where}.CAMERA_ID", "defined twice")
        cameras[camera_id] = ColmapCamera(model, width, height, params, path, where)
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


def _read_model(folder: Path) -> tuple[Path, Path, list[_View]]:
    """(images.txt, the photo folder, the views sorted by name) of a COLMAP folder, every check made."""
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
    views: dict[str, _View] = {}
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
        views[name] = _View(name, quaternion_to_rotation(q), t, intrinsics[camera_id], where)
    if not views:
        raise InputError(source, "images", "no image registered")
    names = sorted(views)
    check_one_to_one(image_dir, [image_dir / name for name in names], source, recursive=True)
    return source, image_dir, [views[name] for name in names]


def _pinhole_view(view: _View, source: Path) -> Camera:
    cam = view.camera
    return Camera(cam.K, view.R, view.t, cam.width, cam.height, view.where).validated(str(source)).with_name(view.name)


def read_colmap(path: str | os.PathLike) -> Capture:
    """Read a COLMAP text model and its ``images/`` into a :class:`Capture` without masks.

    A view whose camera has lens distortion is refused (:func:`undistort_colmap` undistorts it).
    """
    source, image_dir, views = _read_model(Path(path))
    for view in views:
        if view.camera.distortion is not None:
            cam = view.camera
            raise InputError(cam.source, f"{cam.where}.{'PARAMS' if cam.model in MODELS else 'MODEL'}",
                             f"lens distortion ({cam.distortion}) is not read here: `strata import` undistorts it "
                             "(through pycolmap) into a native capture")
    return Capture([image_dir / v.name for v in views], [_pinhole_view(v, source) for v in views], None, None,
                   str(source))


def undistort_colmap(path: str | os.PathLike, work: Path) -> tuple[Capture, int]:
    """Read a COLMAP text model as :func:`read_colmap` does, undistorting the views whose camera has distortion.

    Their photos are undistorted into ``work/images/`` (an empty scratch folder the caller owns, never beside the
    input; the returned capture points there) as PNG, with PINHOLE cameras; an alpha channel is remapped by
    nearest neighbour so that it stays a binary mask. Distortion-free views keep their photo where it is. Returns
    the capture and how many COLMAP cameras were undistorted. Every distorted camera is checked with pycolmap
    before any photo is decoded: a model pycolmap cannot undistort (EQUIRECTANGULAR) is an InputError naming its
    line of ``cameras.txt``.
    """
    source, image_dir, views = _read_model(Path(path))
    # keyed by the camera's line: views sharing a COLMAP camera share its undistortion
    distorted = {v.camera.where: v.camera for v in views if v.camera.distortion is not None}
    colmap: dict[str, pycolmap.Camera] = {}
    if distorted:
        pycolmap = import_pycolmap()
        for key, cam in distorted.items():
            camera = pycolmap.Camera(model=cam.model, width=cam.width, height=cam.height, params=cam.params)
            try:
                pycolmap.undistort_camera(pycolmap.UndistortCameraOptions(), camera)
            except ValueError as exc:  # pycolmap's failed CHECK, e.g. "camera.IsPerspective()"
                raise InputError(cam.source, f"{cam.where}.MODEL", f"pycolmap cannot undistort {cam.model} "
                                 f"cameras ({(str(exc).strip().splitlines() or ['failed'])[0]})") from None
            colmap[key] = camera
    images, cameras = [], []
    for view in views:
        if view.camera.where not in colmap:
            images.append(image_dir / view.name)
            cameras.append(_pinhole_view(view, source))
            continue
        cam, photo = view.camera, image_dir / view.name
        pixels = read_image(photo)
        if pixels.shape[:2] != (cam.height, cam.width):
            raise InputError(photo, "size", f"is {pixels.shape[1]}×{pixels.shape[0]} but {cam.source} "
                             f"{cam.where} says {cam.width}×{cam.height}")
        alpha = alpha_mask(pixels)
        pinhole, out, mask = undistorted(colmap[cam.where], pixels if alpha is None else pixels[:, :, :3], alpha)
        if mask is not None:
            out = np.dstack([out, mask.astype(np.uint8) * 255])
        name = Path(view.name).with_suffix(".png").as_posix()
        (work / "images" / name).parent.mkdir(parents=True, exist_ok=True)
        write_png(work / "images" / name, out)
        images.append(work / "images" / name)
        cameras.append(pinhole_camera(view.R, view.t, pinhole, view.where).validated(str(source)).with_name(name))
    return Capture(images, cameras, None, None, str(source)), len(colmap)
