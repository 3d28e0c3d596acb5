"""The UW CSE 455 photometric-stereo layout (``psmImages``): one fixed camera, one distant light per image.

An object folder ``<name>/`` holds ``<name>.0.tga`` … ``<name>.<N-1>.tga`` and the silhouette
``<name>.mask.tga``; the light directions are in ``lights.txt`` beside the folder (or inside it): a count
``N`` on the first line, then ``N`` unit vectors ``x y z``, one per image in index order.

**Axes of lights.txt.** They are x right, y up, z toward the viewer (a right-handed frame, like OpenGL's
camera), pointing from the surface toward the light; Strata's camera coordinates are x right, y down,
z forward, so ``l_strata = (x, -y, -z)`` (:data:`UW_TO_CAMERA`). This was found from the data, not from a
document: the directions estimated from the set's chrome sphere (:mod:`strata.capture.light_estimation`)
match the file's under this map with a median angle of 2.1° (max 8.5°), while the next best of the 48
axis permutations and sign flips is 15° off (``tests/capture/test_light_estimation.py`` checks it).

**Rules.** Each light must be a unit vector (to 1e-3) on the camera's side of the object: ``z > 0`` in the
file, i.e. ``l_z < 0`` in camera coordinates; a light from behind the object cannot light what the camera
sees of it. The image count must equal the light count, all images share one size, and none is all black.

**Camera (assumed).** The set has no calibration: every image gets the same camera with identity pose and
``K`` with focal length = image width in pixels (a field of view of about 53°) and the principal point at
the image centre ``((W-1)/2, (H-1)/2)``. The lights were estimated orthographically, which is what this
approximation supports; nothing here depends on the focal length.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from strata.capture.capture import Capture, Light
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import image_size, read_image

LIGHTS_FILE = "lights.txt"
UW_TO_CAMERA = np.diag([1.0, -1.0, -1.0])  # lights.txt (x right, y up, z toward the viewer) → camera coordinates
UNIT_TOLERANCE = 1e-3


def _lights_path(folder: Path) -> Path | None:
    for p in (folder / LIGHTS_FILE, folder.parent / LIGHTS_FILE):
        if p.is_file():
            return p
    return None


def _indexed_images(folder: Path) -> dict[int, Path]:
    pattern = re.compile(re.escape(folder.name) + r"\.(\d+)\.tga", re.IGNORECASE)
    found = {}
    for p in folder.iterdir():
        m = pattern.fullmatch(p.name)
        if m and p.is_file():
            found[int(m.group(1))] = p
    return found


def is_uw_psm(folder: str | os.PathLike) -> bool:
    """True for a folder ``<name>/`` with ``<name>.0.tga``, ``<name>.mask.tga`` and a ``lights.txt`` near it."""
    folder = Path(folder)
    return (folder.is_dir() and (folder / f"{folder.name}.0.tga").is_file()
            and (folder / f"{folder.name}.mask.tga").is_file() and _lights_path(folder) is not None)


def read_uw_lights(path: Path) -> np.ndarray:
    """The N×3 light directions of a ``lights.txt``, converted to camera coordinates and checked."""
    try:
        lines = [line.split() for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, "file", f"unreadable ({exc})") from None
    if not lines or len(lines[0]) != 1 or not lines[0][0].isdecimal():
        raise InputError(path, "count", "the first line must be the number of lights")
    count = int(lines[0][0])
    if count != len(lines) - 1:
        raise InputError(path, "count", f"says {count} lights but {len(lines) - 1} follow")
    directions = np.empty((count, 3))
    for i, fields in enumerate(lines[1:]):
        try:
            d = np.array([float(f) for f in fields])
        except ValueError:
            raise InputError(path, f"light {i}", f"not numeric: {' '.join(fields)!r}") from None
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise InputError(path, f"light {i}", f"expected three finite numbers, got {' '.join(fields)!r}")
        if abs(np.linalg.norm(d) - 1.0) > UNIT_TOLERANCE:
            raise InputError(path, f"light {i}", f"not a unit vector (length {np.linalg.norm(d):.6g})")
        if d[2] <= 0.0:
            raise InputError(path, f"light {i}", f"z = {d[2]:g}: the light is behind the object (lights.txt's "
                             "z points toward the viewer and must be positive)")
        directions[i] = UW_TO_CAMERA @ (d / np.linalg.norm(d))
    return directions


def read_uw_psm(folder: str | os.PathLike) -> Capture:
    """Read a UW psmImages object folder as a capture with one assumed camera, the mask and the lights."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "folder", "not a folder")
    lights_path = _lights_path(folder)
    if lights_path is None:
        raise InputError(folder, LIGHTS_FILE, f"not found in {folder} or {folder.parent}")
    mask = folder / f"{folder.name}.mask.tga"
    if not mask.is_file():
        raise InputError(folder, "mask", f"{mask.name} not found")
    found = _indexed_images(folder)
    if not found:
        raise InputError(folder, "images", f"no {folder.name}.<i>.tga images")
    missing = [i for i in range(max(found) + 1) if i not in found]
    if missing:
        raise InputError(folder, "images", f"{folder.name}.{missing[0]}.tga is missing (images are numbered "
                         f"0..{max(found)})")
    images = [found[i] for i in range(len(found))]
    directions = read_uw_lights(lights_path)
    if len(directions) != len(images):
        raise InputError(lights_path, "count", f"{len(directions)} lights for {len(images)} images in {folder}")
    width, height = image_size(images[0])
    for p in [*images[1:], mask]:
        if image_size(p) != (width, height):
            w, h = image_size(p)
            raise InputError(p, "size", f"is {w}×{h} but {images[0].name} is {width}×{height}")
    for p in images:
        if not read_image(p).any():
            raise InputError(p, "image", "all black: no light reached the camera")
    K = np.array([[width, 0.0, (width - 1) / 2], [0.0, width, (height - 1) / 2], [0.0, 0.0, 1.0]])
    cameras = [Camera(K, np.eye(3), np.zeros(3), width, height, p.name).validated(str(folder)) for p in images]
    lights = [Light(p.name, d, 1.0) for p, d in zip(images, directions, strict=True)]
    return Capture(images, cameras, [mask] * len(images), lights, str(lights_path))
