"""The native capture folder: ``images/``, optional ``masks/`` (same stems, 255 = object), ``cameras.json``
(a list of ``{"file", "K", "R", "t", "width", "height"}`` in the OpenCV convention) and optional
``lights.json`` (a list of ``{"file", "direction", "intensity"}``, directions in camera coordinates).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from strata.capture.camera import Camera
from strata.capture.capture import Capture, Light
from strata.capture.images import IMAGE_SUFFIXES, mask_from_pixels, read_image, write_png
from strata.errors import InputError, atomic_path

CAMERAS_FILE = "cameras.json"
LIGHTS_FILE = "lights.json"


def is_native(folder: Path) -> bool:
    return (folder / CAMERAS_FILE).is_file() and (folder / "images").is_dir()


def read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, "JSON", f"not valid JSON ({exc})") from None


def _find_mask(folder: Path, stem: str) -> Path | None:
    for suffix in (".png", *IMAGE_SUFFIXES):
        p = folder / (stem + suffix)
        if p.is_file():
            return p
    return None


def read_native(folder: str | os.PathLike) -> Capture:
    folder = Path(folder)
    cam_path = folder / CAMERAS_FILE
    entries = read_json(cam_path)
    if not isinstance(entries, list):
        raise InputError(cam_path, "cameras", "expected a JSON list of camera objects")
    cameras = [Camera.from_dict(e, str(cam_path)) for e in entries]
    images = []
    for cam in cameras:
        p = folder / "images" / cam.name
        if not cam.name or not p.is_file():
            raise InputError(cam_path, f"{cam.name or 'camera'}.file", f"no such image in {folder / 'images'}")
        images.append(p)
    n_files = sum(1 for p in (folder / "images").iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if n_files != len(cameras):
        raise InputError(cam_path, "cameras", f"{len(cameras)} cameras for {n_files} images in images/")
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


def read_lights(path: Path, files: list[str]) -> list[Light]:
    entries = read_json(path)
    if not isinstance(entries, list):
        raise InputError(path, "lights", "expected a JSON list")
    by_file = {}
    for e in entries:
        if not isinstance(e, dict) or "file" not in e or "direction" not in e:
            raise InputError(path, "lights", "each entry needs 'file' and 'direction'")
        d = np.asarray(e["direction"], dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            raise InputError(path, f"{e['file']}.direction", "expected a finite non-zero 3-vector")
        intensity = float(e.get("intensity", 1.0))
        if not np.isfinite(intensity):
            raise InputError(path, f"{e['file']}.intensity", "not finite")
        by_file[e["file"]] = Light(e["file"], d / np.linalg.norm(d), intensity)
    missing = [f for f in files if f not in by_file]
    if missing:
        raise InputError(path, "lights", f"no light for {missing[0]} ({len(missing)} images lack one)")
    return [by_file[f] for f in files]


def write_native(capture: Capture, dest: str | os.PathLike, masks: list[np.ndarray] | None = None) -> Path:
    """Write ``capture`` as a native folder at ``dest`` (atomically: complete or absent).

    Images are copied byte for byte when already PNG/JPEG, else re-encoded as PNG. Masks come from the
    capture's mask files, from its alpha channels when the images have them, or from ``masks`` if given.
    """
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        entries = []
        write_masks = masks is not None or capture.masks is not None or capture.has_silhouettes
        if write_masks:
            (tmp / "masks").mkdir()
        for i, (src, cam) in enumerate(zip(capture.images, capture.cameras, strict=True)):
            if src.suffix.lower() in (".png", ".jpg", ".jpeg"):
                name = src.name
                pixels = read_image(src)  # decode once to fail on corrupt input, not copy it
                shutil.copyfile(src, tmp / "images" / name)
            else:
                name = src.stem + ".png"
                pixels = read_image(src)
                write_png(tmp / "images" / name, pixels)
            if write_masks:
                if masks is not None:
                    m = masks[i]
                elif capture.masks is not None:
                    m = mask_from_pixels(read_image(capture.masks[i]))
                else:
                    m = capture.mask(i)
                write_png(tmp / "masks" / (Path(name).stem + ".png"), m)
            del pixels
            entries.append(cam.with_name(name).to_dict())
        (tmp / CAMERAS_FILE).write_text(json.dumps(entries, indent=1))
        if capture.lights is not None:
            lights = [{"file": e["file"], "direction": light.direction.tolist(), "intensity": light.intensity}
                      for e, light in zip(entries, capture.lights, strict=True)]
            (tmp / LIGHTS_FILE).write_text(json.dumps(lights, indent=1))
    return dest
