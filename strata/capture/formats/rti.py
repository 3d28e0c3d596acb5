"""RTI captures: a folder of photos and one ``.lp`` light file (RTIBuilder, relight, OpenLIME), one fixed camera.

**The .lp file.** The first (non-blank) line is the number of lights N; then N lines ``name x y z``, one per photo: the
photo's file name and the direction from the surface toward its light. The name is everything before the
last three fields (so it may hold spaces); a name that is a path (RTIBuilder writes the absolute path of the
machine it ran on, with either slash) stands for its last component, looked up beside the ``.lp``. Blank
lines are skipped; line numbers in errors count every line of the file.

**Axes.** ``.lp`` directions are in the RTI convention: x right, y up, z toward the camera, i.e. the surface
frame of a fixed camera (:func:`strata.eval.relight.to_surface_frame`). Strata's camera coordinates are
x right, y down, z forward, so ``l_camera = (x, -y, -z)`` (:data:`LP_TO_CAMERA`, the same map as the UW
``lights.txt``). Files round their directions to a few digits, so each is normalized; a zero-length one is an
error. The horizon rule of :mod:`strata.capture.formats.native` applies: ``-0.1 ≤ z ≤ 0`` is kept with a
warning, ``z < -0.1`` refused.

**Rules.** Each named photo must exist, be named once and have the size of the first; every photo in the
folder must be named (an unnamed photo is refused, as in the native folder), except a ground-truth normal map
``normals.<ext>`` that RTI benchmarks (SynthRTI) keep beside the photos, which is not a photo and is left out.

**Camera (assumed).** An RTI capture has no calibration, and the native convention needs a camera: every photo
gets the same pinhole with identity pose, focal length = image width in pixels (a horizontal field of view of
about 53°) and the principal point at the image centre ``((W-1)/2, (H-1)/2)``, as for the UW set. Relighting
with a fixed camera does not depend on it (image space is texture space).

A folder holding one ``.lp`` is detected as this layout; where a folder holds several (SynthRTI's ``Dome``
and ``Test`` live in separate folders, but a user's may not), the ``.lp`` file is passed instead of its folder.
:func:`read_light_file` also reads a ``.lp`` or ``lights.json`` on its own, for ``strata relight build
--lights`` (a calibrated dome's directions for a capture without a sphere); :func:`match_lights` pairs them
with a capture's photos, which may then be a plain folder of photos (:func:`read_photo_folder`).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path, PureWindowsPath

import numpy as np

from strata.capture.capture import Capture, Light
from strata.capture.formats.native import check_horizon, read_lights, the_one_file
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import IMAGE_SUFFIXES, image_size

LP_SUFFIX = ".lp"
LP_TO_CAMERA = np.diag([1.0, -1.0, -1.0])  # .lp (x right, y up, z toward the camera) → camera coordinates
NOT_PHOTOS = ("normals",)  # stems of images that RTI benchmarks keep beside the photos: ground-truth normal maps
_COUNT = re.compile(r"[0-9]+")
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # ASCII digits only
LP_FRAME = "z toward the camera"


def lp_files(folder: Path) -> list[Path]:
    """The ``.lp`` files in a folder, sorted by name."""
    try:
        return sorted(p for p in folder.iterdir() if p.suffix.lower() == LP_SUFFIX and p.is_file())
    except OSError:
        return []


def is_rti(folder: Path) -> bool:
    """True for a folder that holds at least one ``.lp`` file."""
    return folder.is_dir() and bool(lp_files(folder))


def find_lp_file(path: Path) -> Path:
    """``path`` itself if it is a file, else the one ``.lp`` in the folder ``path``."""
    return the_one_file(path, lp_files(path), "*" + LP_SUFFIX, "RTI light file")


def read_lp(path: str | os.PathLike) -> list[tuple[int, str, np.ndarray]]:
    """The entries of a ``.lp`` file: (line number, photo name, unit direction in camera coordinates).

    Every error names the file, the line and the field: ``dirs.lp: line 5 (image04.jpg).z: ...``.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, "file", f"unreadable ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # RTIBuilder on Windows writes paths in the local code page
    lines = [(n, line.strip()) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines:
        raise InputError(path, "line 1 (count)", "the file is empty: expected the number of lights")
    count_line, count_text = lines[0]
    if not _COUNT.fullmatch(count_text):
        raise InputError(path, f"line {count_line} (count)",
                         f"expected the number of lights, got {_shown(count_text)}")
    count = int(count_text) if len(count_text) <= 12 else math.inf
    if count != len(lines) - 1:
        says = count_text if len(count_text) <= 24 else f"a {len(count_text)}-digit number of"
        raise InputError(path, f"line {count_line} (count)", f"says {says} lights but {len(lines) - 1} "
                         f"line{'s' if len(lines) != 2 else ''} follow")
    entries = []
    for n, line in lines[1:]:
        tokens = line.rsplit(None, 3)
        if len(tokens) != 4:
            raise InputError(path, f"line {n}", f"expected `name x y z`, got {_shown(line)}")
        name, values = tokens[0], tokens[1:]
        where = f"line {n} ({_shown_name(name)})"
        d = np.empty(3)
        for k, (axis, value) in enumerate(zip("xyz", values, strict=True)):
            if not _NUMBER.fullmatch(value):
                raise InputError(path, f"{where}.{axis}", f"expected a number, got {_shown(value)}")
            d[k] = float(value)
            if not math.isfinite(d[k]):
                raise InputError(path, f"{where}.{axis}", f"expected a finite number, got {_shown(value)}")
        largest = float(np.abs(d).max())
        if largest == 0.0:
            raise InputError(path, f"{where}.direction", f"zero length ({' '.join(values)}): no direction")
        d = d / largest  # first, so that neither 1e300 nor 1e-300 over- or underflows the length
        entries.append((n, name, d / np.linalg.norm(d)))
    check_horizon([d[2] for _, _, d in entries], [name for _, name, _ in entries], path,
                  lambda i: f"line {entries[i][0]} ({_shown_name(entries[i][1])}).z", lambda z: f"{z + 0.0:g}",
                  LP_FRAME)
    return [(n, name, LP_TO_CAMERA @ d) for n, name, d in entries]


def photo_name(name: str) -> str:
    """The file name an ``.lp`` entry stands for: its last path component (either slash)."""
    return PureWindowsPath(name).name if ("\\" in name or "/" in name) else name


def read_rti(path: str | os.PathLike) -> Capture:
    """Read an RTI folder (or its ``.lp`` file) as a capture with one assumed camera and the file's lights."""
    lp = find_lp_file(Path(path))
    folder = lp.parent
    entries = read_lp(lp)
    images, seen = [], {}
    for n, name, _ in entries:
        file = photo_name(name)
        where = f"line {n} ({_shown_name(name)})"
        image = folder / file
        if not file or file in (".", "..") or not image.is_file():
            raise InputError(lp, f"{where}.name", f"no such photo in {folder}")
        if image.suffix.lower() not in IMAGE_SUFFIXES:
            raise InputError(lp, f"{where}.name", f"not an image file (expected one of {', '.join(IMAGE_SUFFIXES)})")
        if image.resolve() in seen:
            raise InputError(lp, f"{where}.name", f"{file} is named twice (first on line {seen[image.resolve()]})")
        seen[image.resolve()] = n
        images.append(image)
    present = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                     and p.stem.lower() not in NOT_PHOTOS)
    extra = [p for p in present if p.resolve() not in seen]
    if extra:
        raise InputError(lp, "lights", f"{len(entries)} lights for {len(present)} photos in {folder}: {extra[0].name} "
                         "has no light (every photo beside the .lp must be named in it)")
    lights = [Light(p.name, d, 1.0) for p, (_, _, d) in zip(images, entries, strict=True)]
    return Capture(images, _cameras(images, lp), None, lights, str(lp))


def read_photo_folder(folder: str | os.PathLike) -> Capture:
    """A plain folder of photos from one fixed camera, without lights (they come from ``--lights``): every image
    in it but ``normals.<ext>``, in natural name order (``img2`` before ``img10``), with the assumed camera."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "folder", "not a folder")
    images = sorted((p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                     and p.stem.lower() not in NOT_PHOTOS), key=_natural)
    if not images:
        raise InputError(folder, "images", f"no photos ({', '.join(IMAGE_SUFFIXES)}) in this folder")
    return Capture(images, _cameras(images, folder), None, None, str(folder))


def _cameras(images: list[Path], source: Path) -> list[Camera]:
    """The assumed camera (module docstring) for each photo, after checking that they share one size."""
    width, height = image_size(images[0])
    for p in images[1:]:
        if image_size(p) != (width, height):
            w, h = image_size(p)
            raise InputError(p, "size", f"is {w}×{h} but {images[0].name} is {width}×{height}: a fixed camera's "
                             "photos share one size")
    K = np.array([[width, 0.0, (width - 1) / 2], [0.0, width, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return [Camera(K, np.eye(3), np.zeros(3), width, height, p.name).validated(str(source)) for p in images]


def _natural(path: Path) -> list:
    return [(0, int(t), "") if t.isdigit() and t.isascii() else (1, 0, t)
            for t in re.split(r"([0-9]+)", path.name.lower()) if t]


def read_light_file(path: str | os.PathLike) -> list[Light]:
    """The lights of a ``.lp`` or a ``lights.json`` on its own (camera coordinates), named by photo file name."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "--lights", "no such file")
    if path.suffix.lower() == LP_SUFFIX:
        return [Light(photo_name(name), d, 1.0) for _, name, d in read_lp(path)]
    if path.suffix.lower() == ".json":
        return read_lights(path)
    raise InputError(path, "--lights", "expected a .lp light file or a lights.json")


class MatchedByOrderWarning(UserWarning):
    """A light file names none of the capture's photos; its lights were paired with the photos in order."""


def match_lights(images: Sequence[Path], lights: Sequence[Light], source: str | os.PathLike) -> list[Light]:
    """One light per photo, in the photos' order: by file name, or, when the file names none of the photos and
    has one light per photo, in order (a dome's calibration names the photos of its calibration sphere; the
    i-th light goes to the i-th photo, with a warning saying so)."""
    by_name = {}
    for light in lights:
        if light.file in by_name:
            raise InputError(source, "lights", f"{light.file} has two lights")
        by_name[light.file] = light
    names = [Path(p).name for p in images]
    if not any(n in by_name for n in names):
        if len(lights) != len(names):
            raise InputError(source, "lights", f"names none of the capture's photos (e.g. {names[0]}), and its "
                             f"{len(lights)} lights cannot be paired in order with {len(names)} photos")
        warnings.warn(f"{source}: names none of the capture's photos; its {len(lights)} lights are paired with the "
                      f"photos in order ({lights[0].file} → {names[0]}, …)", MatchedByOrderWarning, stacklevel=2)
        return [Light(n, light.direction, light.intensity) for n, light in zip(names, lights, strict=True)]
    missing = [n for n in names if n not in by_name]
    if missing:
        raise InputError(source, "lights", f"no light for {missing[0]} ({len(missing)} of {len(names)} photos lack "
                         "one)")
    return [by_name[n] for n in names]


def _shown(text: str, limit: int = 40) -> str:
    return repr(text) if len(text) <= limit else repr(text[:limit - 1] + "…")


def _shown_name(name: str) -> str:
    return name if len(name) <= 60 and name.isprintable() else _shown(name, 60)
