"""Which way is up in a capture, and the rotation that stands a captured model up in glTF's +Y-up world.

A capture's world frame is whatever its calibration chose: z up for a turntable pattern or Blender's NeRF
scenes, something arbitrary for Middlebury's dino. glTF viewers (three.js, Blender, model-viewer) take +Y as
up, so a model written in its capture frame lies on its side there. The model file keeps the positions (and the
dynamic texture's directions) in the capture frame and puts the rotation into its root node; Strata's reader
reads the mesh in its own frame, so the capture's cameras still see it as the photos did.

**Up.** Camera i's image axes in world coordinates are the rows of its R: x (right) rᵢ₀, y (down) rᵢ₁.
Photographers hold the camera level and turntables turn about the vertical, so each image's up −rᵢ₁ is the
world's up tipped toward or away from the object by the view's elevation; around a ring or over a hemisphere
those tips cancel, and the mean a = (1/m) Σ(−rᵢ₁) points up. Some captures are shot in portrait: Middlebury's
dino images all have the object's up along +x (image x ≈ world +y in every view, mean 0.96; their mean −y is
0.04 long). So the mean is taken of each of −y, +x, −x, +y and the longest wins (but −y, the upright grip,
unless the winner is longer by :data:`UPRIGHT_MARGIN`), if it is at least :data:`MIN_AGREEMENT` long; else
the images disagree, up is unknown and the rotation the identity. +x before −x is the usual portrait grip (the
camera turned counter-clockwise, shutter on top). When the winner is not −y its sign is a guess, so the
cameras' side decides where that is clear: e = the mean unit direction from the object to the cameras, and u
is flipped to u·e > 0 when |u·e| ≥ :data:`MIN_ELEVATION` (cameras look down at an object more often than up).
Calibrated frames are usually axis-aligned, so a u within :data:`SNAP_DEGREES` of a world axis ±e_k is taken
to be that axis exactly.

**Front.** glTF viewers look down −Z by default, so the side the first photo saw is turned toward +Z: the
direction f from the object's centre to the first camera whose direction is not along u, made perpendicular
to u. The rotation M has rows (u × f, u, f): it maps capture coordinates to glTF's, M u = +Y, M f = +Z.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strata.core.camera import Camera

SNAP_DEGREES = 10.0
MIN_AGREEMENT = 0.5
# Photos are upright unless another image axis agrees this much better (a rolling camera lets +x and −y agree
# alike: the hotel's 51 frames give 0.9955 and 0.9947; the dino's portrait shots 0.96 against 0.04).
UPRIGHT_MARGIN = 0.05
MIN_ELEVATION = 0.1
# The image directions that may be up, in order of preference: (row of R, sign).
IMAGE_UPS = (("-y", 1, -1.0), ("+x", 0, 1.0), ("-x", 0, -1.0), ("+y", 1, 1.0))


@dataclass(frozen=True, eq=False)
class Orientation:
    """``up`` (3,) the capture's up axis in its frame (None when the views disagree), ``estimate`` (3,) the
    mean image direction it came from (before snapping and the cameras' side), ``image_axis`` which image
    direction that was (``-y``: the images are upright), ``rotation`` (3, 3) capture frame → glTF +Y up."""

    up: np.ndarray | None
    estimate: np.ndarray
    image_axis: str
    rotation: np.ndarray

    def summary(self) -> str:
        if self.up is None:
            return "up unknown (the images' up directions disagree): left as captured"
        return (f"up {','.join(f'{v:g}' for v in np.round(self.up, 4))} in the capture's frame (images' "
                f"{self.image_axis}, agreement {np.linalg.norm(self.estimate):.2f})")


def capture_up(cameras: Sequence[Camera], centre: np.ndarray) -> tuple[np.ndarray | None, np.ndarray, str]:
    """(up, estimate, image axis): see the module text; up is None when the images disagree."""
    rows = np.array([np.asarray(c.R, np.float64) for c in cameras])
    means = [(name, sign * rows[:, row].mean(axis=0)) for name, row, sign in IMAGE_UPS]
    name, estimate = max(means, key=lambda m: float(np.linalg.norm(m[1])) - 1e-9 * [n for n, _ in means].index(m[0]))
    if np.linalg.norm(means[0][1]) >= np.linalg.norm(estimate) - UPRIGHT_MARGIN:
        name, estimate = means[0]  # upright unless another image axis agrees clearly better
    length = float(np.linalg.norm(estimate))
    if length < MIN_AGREEMENT:
        return None, estimate, name
    up = estimate / length
    if name != "-y":
        towards = np.array([c.centre for c in cameras]) - np.asarray(centre, np.float64)
        towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-300)
        side = float(up @ towards.mean(axis=0))
        if abs(side) >= MIN_ELEVATION and side < 0:
            up = -up
    axis = int(np.argmax(np.abs(up)))
    if np.degrees(np.arccos(min(abs(up[axis]), 1.0))) < SNAP_DEGREES:
        up = np.eye(3)[axis] * np.sign(up[axis])
    return up, estimate, name


def capture_orientation(cameras: Sequence[Camera], centre: np.ndarray) -> Orientation:
    """The capture's up and the rotation into glTF's frame for an object at ``centre`` (see the module text)."""
    centre = np.asarray(centre, np.float64)
    up, estimate, name = capture_up(cameras, centre)
    if up is None:
        return Orientation(None, estimate, name, np.eye(3))
    front = None
    for camera in cameras:
        f = camera.centre - centre
        f = f - (f @ up) * up
        if np.linalg.norm(f) > 1e-6 * max(float(np.linalg.norm(camera.centre - centre)), 1e-12):
            front = f / np.linalg.norm(f)
            break
    if front is None:  # every camera looks along the up axis: any perpendicular will do
        front = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
        front /= np.linalg.norm(front)
    return Orientation(up, estimate, name, np.stack([np.cross(up, front), up, front]))


def welded_vertex_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smooth unit vertex normals (n, 3) float32 of a mesh whose seam vertices are split (an atlas copies a
    vertex once per chart): vertices at the same position are welded first, so both sides of a seam get the
    same area-weighted normal, the mean of the faces around the point."""
    positions = np.asarray(positions, np.float64)
    weld = np.unique(positions, axis=0, return_inverse=True)[1].reshape(-1)
    corners = positions[faces]
    area_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # 2·area · n
    summed = np.zeros((weld.max() + 1, 3))
    for k in range(3):
        np.add.at(summed, weld[faces[:, k]], area_normals)
    normals = summed[weld]
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    fallback = np.zeros_like(normals)
    fallback[:, 2] = 1.0
    return np.where(length > 0, normals / np.maximum(length, 1e-300), fallback).astype(np.float32)
