"""A fixed-camera capture under known lights, as the relighting commands take it (thesis ch. 4).

:func:`lit_capture` gives the photos and their camera-frame light directions (x right, y down, z forward,
toward the light): from the capture's own lights (``lights.json``, UW ``lights.txt``, an RTI ``.lp``), from a
light file given apart (a calibrated dome's, for a folder of photos without lights), or estimated from a chrome
or matte sphere in view (:mod:`strata.capture.light_estimation`). Every photo must have the first one's size
and not be all black; lights more than the horizon rule's 0.1 below the horizon are refused.
:func:`fixed_camera` is the capture's one camera.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from strata.capture.capture import Capture
from strata.capture.formats import load_capture
from strata.capture.formats.native import HORIZON, check_horizon
from strata.capture.formats.rti import match_lights, read_light_file, read_photo_folder
from strata.capture.light_estimation import Circle, chrome_light, luminance, matte_light
from strata.core.camera import Camera
from strata.core.errors import InputError


def lit_capture(path: Path, sphere: tuple[str, Circle] | None = None, lights_file: Path | None = None
                ) -> tuple[Capture, list[np.ndarray], np.ndarray]:
    """Photos and camera-frame light directions: from the capture's lights, a light file, or a sphere.

    With a light file, CAPTURE may also be a plain folder of photos (the lights come from the file)."""
    try:
        capture = load_capture(path)
    except InputError as exc:
        if lights_file is None or exc.field != "layout" or not Path(path).is_dir():
            raise
        capture = read_photo_folder(path)
    photos = []
    for i in range(len(capture)):
        photos.append(capture.image(i)[..., :3])
        if photos[-1].shape != photos[0].shape:
            raise InputError(capture.images[i], "size", "a fixed-camera capture needs images of one size")
        if not photos[-1].any():
            raise InputError(capture.images[i], "image", "all black: no light reached the camera")
    if sphere is not None:
        kind, circle = sphere
        circle = circle.validated(photos[0].shape[1], photos[0].shape[0], "--sphere")
        if kind == "chrome":
            estimate = chrome_light
        else:
            def estimate(c: np.ndarray, circ: Circle, source: str) -> np.ndarray:
                return matte_light(c, circ, source=source).direction
        lights = np.array([estimate(luminance(p), circle, source=str(f)) for p, f in zip(photos, capture.images,
                                                                                          strict=True)])
        check_horizon(-lights[:, 2], [p.name for p in capture.images], "--sphere",
                      lambda i: f"{capture.images[i].name} (estimated light)", lambda z: f"{-z + 0.0:g}",
                      "camera coordinates, z forward")
    elif lights_file is not None:
        matched = match_lights(capture.images, read_light_file(lights_file), lights_file)
        lights = np.array([light.direction for light in matched])
    elif capture.lights is None:
        raise InputError(capture.source or path, "lights", "the capture has no light directions: give lights.json "
                         "or --sphere chrome:cx,cy,r")
    else:
        lights = np.array([light.direction for light in capture.lights])
    behind = np.flatnonzero(~(lights[:, 2] <= HORIZON))  # the readers apply the horizon rule; this is its bound
    if behind.size:
        raise InputError(capture.source or path, f"light {behind[0]}", f"more than {HORIZON:g} below the horizon: "
                         "the light must be on the camera's side of the surface (z ≤ 0.1 in camera coordinates)")
    return capture, photos, lights


def fixed_camera(capture: Capture) -> Camera:
    """The capture's one camera (every image's, as a fixed-camera capture has), or InputError."""
    first = capture.cameras[0]
    for i, camera in enumerate(capture.cameras[1:], start=1):
        if not (np.allclose(camera.K, first.K, rtol=1e-6, atol=1e-9) and np.allclose(camera.R, first.R, atol=1e-9)
                and np.allclose(camera.t, first.t, rtol=1e-6, atol=1e-9)):
            raise InputError(capture.source, f"{camera.name or f'camera {i}'}", "differs from the first image's "
                             "camera: a relightable model needs one fixed camera for every photo")
    return first
