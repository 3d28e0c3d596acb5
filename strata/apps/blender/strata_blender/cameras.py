"""Strata's OpenCV cameras as Blender cameras (pure numpy: the CLI's tests check it outside Blender).

Strata: world → camera x_c = R X + t, x right, y down, z forward; pixel u ~ K x_c with pixel centres at integer
coordinates, so the image spans [−½, w − ½] × [−½, h − ½]. Blender: the camera looks down its local −z with +y up;
its image plane spans the sensor, pixel (i, j) centred at (i + ½, j + ½) from the top-left corner.

* Pose: camera → Strata world is [Rᵀ · diag(1, −1, −1) | c] with c = −Rᵀ t; Blender's world is C · G₀ of that
  (:func:`strata_blender.importer.world_from_strata`).
* Focal length: sensor fit Horizontal, so one pixel's width spans sensor_width / w on the sensor; the lens is
  f_x · sensor_width / w (in the sensor's millimetres).
* Non-square pixels: Blender's viewplane is w × (h · a_y / a_x) pixel widths tall, so a_y / a_x = f_x / f_y.
  Blender wants both aspects ≥ 1: a_x = f_y / min(f_x, f_y), a_y = f_x / min(f_x, f_y).
* Principal point: Blender's image centre is at pixel ((w − 1)/2, (h − 1)/2); its shift is in units of the
  fitted (horizontal) viewplane size, w pixel widths: shift_x = ((w − 1)/2 − c_x) / w and, with y up and each row
  f_x/f_y pixel widths tall, shift_y = (c_y − (h − 1)/2) · (f_x / f_y) / w.
* Skew (K[0, 1] ≠ 0) has no Blender equivalent: it is left out (:func:`blender_camera` says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SENSOR_WIDTH = 36.0  # millimetres; any value works, only lens / sensor_width matters


@dataclass(frozen=True)
class BlenderCamera:
    matrix_world: np.ndarray  # 4×4, camera → Blender world
    lens: float
    sensor_width: float
    shift_x: float
    shift_y: float
    pixel_aspect_x: float
    pixel_aspect_y: float
    width: int
    height: int
    skew: float  # K[0, 1], not representable


def blender_camera(K, R, t, width: int, height: int, world_from_strata: np.ndarray) -> BlenderCamera:
    """The Blender camera that sees what the OpenCV camera (K, R, t, width × height) sees (module docstring)."""
    K, R, t = (np.asarray(a, np.float64) for a in (K, R, t))
    pose = np.eye(4)
    pose[:3, :3] = R.T @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = -R.T @ t
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    low = min(fx, fy)
    return BlenderCamera(np.asarray(world_from_strata, np.float64) @ pose, fx * SENSOR_WIDTH / width, SENSOR_WIDTH,
                         ((width - 1) / 2 - cx) / width, (cy - (height - 1) / 2) * (fx / fy) / width,
                         fy / low, fx / low, int(width), int(height), float(K[0, 1]))


def projection(camera: BlenderCamera) -> np.ndarray:
    """The 3×3 intrinsics K that ``camera`` realises, back in Strata's pixel convention (the inverse map)."""
    fx = camera.lens * camera.width / camera.sensor_width
    fy = fx * camera.pixel_aspect_x / camera.pixel_aspect_y  # a_y / a_x = f_x / f_y
    cx = (camera.width - 1) / 2 - camera.shift_x * camera.width
    cy = (camera.height - 1) / 2 + camera.shift_y * camera.width * fy / fx
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
