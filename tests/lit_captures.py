"""Small lit captures for the relighting tests: a Lambertian relief under lights on the upper hemisphere."""

from __future__ import annotations

import json

import numpy as np

from strata.capture.camera import intrinsics
from strata.capture.images import write_png
from strata.colour import linear_to_srgb8


def relief_capture(count: int = 16, size: int = 32, seed: int = 0):
    """A bumpy Lambertian relief with a smoothly varying albedo under ``count`` lights on the upper hemisphere."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    height = 0.08 * np.sin(9 * x) * np.cos(7 * y)
    gy, gx = np.gradient(height, 1 / size)
    normals = np.dstack([-gx, gy, np.ones_like(gx)])  # surface frame: x right, y up, z toward the camera
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    albedo = np.dstack([0.2 + 0.5 * x, 0.5 - 0.2 * y, 0.7 - 0.5 * x])
    elevation = rng.uniform(np.radians(25), np.radians(80), count)
    azimuth = rng.uniform(0, 2 * np.pi, count)
    surface = np.stack([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation),
                        np.sin(elevation)], 1)
    photos = [linear_to_srgb8(albedo * (0.05 + np.clip(normals @ light, 0, None))[..., None]) for light in surface]
    return photos, surface * np.array([1.0, -1.0, -1.0])  # lights in the brief's camera frame


def write_lit_capture(folder, photos, lights):
    (folder / "images").mkdir(parents=True)
    cams, entries = [], []
    h, w = photos[0].shape[:2]
    for i, (p, light) in enumerate(zip(photos, lights, strict=True)):
        name = f"img{i:02d}.png"
        write_png(folder / "images" / name, p)
        cams.append({"file": name, "K": intrinsics(w, w, h).tolist(), "R": np.eye(3).tolist(), "t": [0, 0, 0],
                     "width": w, "height": h})
        entries.append({"file": name, "direction": light.tolist(), "intensity": 1.0})
    (folder / "cameras.json").write_text(json.dumps(cams))
    (folder / "lights.json").write_text(json.dumps(entries))
    return folder
