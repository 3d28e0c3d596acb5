"""The native capture folder, and the checks every importer shares.

Layout: ``images/`` (PNG/JPEG), optional ``masks/`` (same stems, 255 = object), ``cameras.json`` (a list of
``{"file", "K", "R", "t", "width", "height"}`` in Strata's OpenCV convention, see
:mod:`strata.core.camera`) and optional ``lights.json`` (a list of ``{"file", "direction", "intensity"}``,
directions in camera coordinates). Nothing is converted here: the native folder *is* the convention, and
numbers are written with Python's shortest round-tripping float repr, so write → read is exact.

**The horizon rule** (every light file: ``lights.json`` here, RTI ``.lp``): a light must shine on the side
of the surface the camera sees. One on or just below the horizon, at most :data:`HORIZON` below it (camera
``0 ≤ l_z ≤ 0.1``; in the surface frame, x right, y up, z toward the camera, ``-0.1 ≤ z ≤ 0``), is kept with
one warning for the file: domes put their lowest ring there and round the directions. One further below is
refused, naming it (:func:`check_horizon`).

Every image in ``images/`` must have exactly one camera and every camera one image; the importers apply the
same rule to their image folders (:func:`check_one_to_one`).
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from strata.capture.capture import Capture, Light
from strata.core import fields
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import IMAGE_SUFFIXES, alpha_mask, write_png
from strata.core.jsonio import read_json
from strata.core.outputs import atomic_path

CAMERAS_FILE = "cameras.json"
UNIT_TOLERANCE = 1e-3  # how far from 1 a light direction's length may be (files round their floats)
HORIZON = 0.1  # how far below the horizon (the surface frame's z) a light may be and be kept, with a warning
LIGHTS_FILE = "lights.json"
COPIED_SUFFIXES = (".png", ".jpg", ".jpeg")  # written byte for byte; anything else is re-encoded as PNG


def is_native(folder: Path) -> bool:
    return (folder / CAMERAS_FILE).is_file() and (folder / "images").is_dir()


def check_one_to_one(folder: Path, images: list[Path], source: str | os.PathLike, recursive: bool = False) -> None:
    """Raise unless ``images`` lists every image file in ``folder`` exactly once (and nothing else)."""
    counts = Counter(p.resolve() for p in images)
    twice = [p for p in images if counts[p.resolve()] > 1]
    if twice:
        raise InputError(source, "cameras", f"{twice[0].name} has {counts[twice[0].resolve()]} cameras")
    files = folder.rglob("*") if recursive else folder.iterdir()
    present = {p.resolve() for p in files if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()}
    extra = sorted(present - set(counts))
    if extra:
        raise InputError(source, "cameras", f"{len(images)} cameras for {len(present)} images in {folder}: "
                         f"{extra[0].name} has no camera")


def the_one_file(path: Path, found: list[Path], pattern: str, what: str) -> Path:
    """``path`` itself if it is a file, else the one of ``found`` (the ``pattern`` files in the folder
    ``path``), or InputError when there is none or more than one; ``what`` names one such file."""
    if path.is_file():
        return path
    if not found:
        raise InputError(path, pattern, f"no {what} in this folder")
    if len(found) > 1:
        plural = what.split(" ", 1)[-1] + "s"  # "RTI light file" → "light files", as the messages said
        raise InputError(path, pattern, f"{len(found)} {plural} ({', '.join(p.name for p in found)}): "
                         "pass the one to use")
    return found[0]


def _find_mask(folder: Path, stem: str) -> Path | None:
    for suffix in (".png", *IMAGE_SUFFIXES):
        p = folder / (stem + suffix)
        if p.is_file():
            return p
    return None


def read_native(folder: str | os.PathLike) -> Capture:
    folder = Path(folder)
    cam_path = folder / CAMERAS_FILE
    entries = fields.json_list(read_json(cam_path), cam_path, "cameras")
    cameras = [Camera.from_dict(e, str(cam_path)) for e in entries]
    images = []
    for cam in cameras:
        p = folder / "images" / cam.name
        if Path(cam.name).name != cam.name:
            raise InputError(cam_path, f"{cam.name}.file", "expected the name of a file in images/, not a path")
        if not cam.name or not p.is_file():
            raise InputError(cam_path, f"{cam.name or 'camera'}.file", f"no such image in {folder / 'images'}")
        images.append(p)
    check_one_to_one(folder / "images", images, cam_path)
    masks = None
    if (folder / "masks").is_dir():
        masks = []
        for p in images:
            m = _find_mask(folder / "masks", p.stem)
            if m is None:
                raise InputError(folder / "masks", p.stem, "no mask for this image")
            masks.append(m)
    lights = read_lights(folder / LIGHTS_FILE, [p.name for p in images]) if (folder / LIGHTS_FILE).is_file() \
        else None
    return Capture(images, cameras, masks, lights, str(cam_path))


class HorizonWarning(UserWarning):
    """Some lights are on or just below the horizon (within :data:`HORIZON`); they were kept."""


def check_horizon(up: Sequence[float], names: Sequence[str], source: str | os.PathLike,
                  field: Callable[[int], str], spelled: Callable[[float], str], frame: str) -> None:
    """The horizon rule (module docstring) for lights at heights ``up`` above the horizon (the surface frame's z).

    Refuses the first light more than :data:`HORIZON` below it, naming ``field(i)``; warns once for the file
    about those on or just below it. ``spelled(z)`` writes a height as the file's own z, and ``frame`` names the
    file's axes, for the messages.
    """
    up = np.asarray(up, dtype=np.float64)
    below = np.flatnonzero(up < -HORIZON)
    if below.size:
        i = int(below[0])
        raise InputError(source, field(i), f"z = {spelled(up[i])} ({frame}): more than {HORIZON:g} below the horizon "
                         f"({len(below)} light{'s are' if len(below) > 1 else ' is'}), so it cannot light the side of "
                         "the surface the camera sees")
    low = np.flatnonzero(up <= 0.0)
    if low.size:
        shown = ", ".join(names[i] for i in low[:3]) + (", …" if low.size > 3 else "")
        lo, hi = sorted((spelled(-HORIZON), spelled(0.0)), key=float)
        warnings.warn(f"{source}: {low.size} light{'s' if low.size > 1 else ''} at or below the horizon "
                      f"({lo} ≤ z ≤ {hi}, {frame}) kept: {shown}", HorizonWarning, stacklevel=3)


def read_lights(path: Path, files: list[str] | None = None) -> list[Light]:
    """The lights of ``lights.json``: one per name in ``files`` (in that order), or every entry if None.

    Directions are in camera coordinates (z forward), so a light's height above the horizon is ``-l_z``; the
    horizon rule (module docstring) applies to the lights returned.
    """
    entries = fields.json_list(read_json(path), path, "lights")
    by_file = {}
    for i, e in enumerate(entries):
        e = fields.json_object(e, path, f"lights[{i}]")
        file = fields.string(e.get("file", fields.MISSING), path, f"lights[{i}].file")
        d = fields.vector(e.get("direction", fields.MISSING), path, f"{file}.direction")
        intensity = fields.number(e.get("intensity", 1.0), path, f"{file}.intensity", positive=True)
        if abs(np.linalg.norm(d) - 1.0) > UNIT_TOLERANCE:
            raise InputError(path, f"{file}.direction", f"not a unit vector (length {np.linalg.norm(d):.6g})")
        if file in by_file:
            raise InputError(path, f"lights[{i}].file", f"{file} has two lights")
        by_file[file] = Light(file, d / np.linalg.norm(d), intensity)
    if files is not None:
        missing = [f for f in files if f not in by_file]
        if missing:
            raise InputError(path, "lights", f"no light for {missing[0]} ({len(missing)} images lack one)")
    lights = list(by_file.values()) if files is None else [by_file[f] for f in files]
    check_horizon([-light.direction[2] for light in lights], [light.file for light in lights], path,
                  lambda i: f"{lights[i].file}.direction", lambda z: f"{-z + 0.0:g}", "camera coordinates, z forward")
    return lights


def write_native(capture: Capture, dest: str | os.PathLike, masks: list[np.ndarray] | None = None) -> Path:
    """Write ``capture`` as a native folder at ``dest`` (atomically: complete or absent).

    Every image is decoded in full and checked against its camera's size, so corrupt input fails here rather
    than being copied; PNG/JPEG files are then copied byte for byte, others re-encoded as PNG. Masks come
    from ``masks`` if given, else from the capture's mask files, else from the images' alpha channels when
    they have one; a capture with none of these gets no ``masks/``.
    """
    dest = Path(dest)
    names = [src.name if src.suffix.lower() in COPIED_SUFFIXES else src.stem + ".png" for src in capture.images]
    counts = Counter(Path(n).stem for n in names)
    clash = [n for n in names if counts[Path(n).stem] > 1]
    if clash:
        raise InputError(capture.source, "images", f"{counts[Path(clash[0]).stem]} images share the name "
                         f"{Path(clash[0]).stem!r}; a native folder needs one image per name")
    if masks is not None and len(masks) != len(capture):
        raise InputError(capture.source, "masks", f"{len(masks)} masks for {len(capture)} images")
    write_masks = masks is not None or capture.has_silhouettes
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        if write_masks:
            (tmp / "masks").mkdir()
        entries = []
        for i, (src, name, cam) in enumerate(zip(capture.images, names, capture.cameras, strict=True)):
            pixels = capture.image(i)
            if src.suffix.lower() in COPIED_SUFFIXES:
                shutil.copyfile(src, tmp / "images" / name)
            else:
                write_png(tmp / "images" / name, pixels)
            if write_masks:
                write_png(tmp / "masks" / (Path(name).stem + ".png"), _mask_to_write(capture, i, pixels, masks))
            entries.append(cam.with_name(name).to_dict())
        (tmp / CAMERAS_FILE).write_text(_json_lines(entries))
        if capture.lights is not None:
            lights = [{"file": e["file"], "direction": light.direction.tolist(), "intensity": light.intensity}
                      for e, light in zip(entries, capture.lights, strict=True)]
            (tmp / LIGHTS_FILE).write_text(_json_lines(lights))
    return dest


def _json_lines(entries: list[dict]) -> str:
    """A JSON list with one entry per line: compact, yet readable and diffable."""
    return "[\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]\n"


def _mask_to_write(capture: Capture, i: int, pixels: np.ndarray, masks: list[np.ndarray] | None) -> np.ndarray:
    """View i's mask: from ``masks`` if given, else the capture's mask file, else the decoded image's alpha."""
    cam = capture.cameras[i]
    if masks is not None:
        m = np.asarray(masks[i], dtype=bool)
        if m.shape != (cam.height, cam.width):
            raise InputError(capture.source, f"masks[{i}]",
                             f"is {m.shape[1]}×{m.shape[0]} but its camera says {cam.width}×{cam.height}")
        return m
    if capture.masks is not None:
        return capture.mask(i)
    m = alpha_mask(pixels)
    if m is None:
        raise InputError(capture.images[i], "alpha", "the first image has an alpha channel but this one has none")
    return m
