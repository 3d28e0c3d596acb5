"""A synthetic turntable capture of a procedural object, made from nothing (for the demo and tests).

The object is a signed distance field: a box with a round tunnel through it (a concavity that the
silhouettes do reveal, from views along the tunnel) and a sphere on top. Views on two rings around the
vertical axis are rendered by sphere tracing the field (march t ← t + f(o + t d) until f < ε), shaded with
a Lambert term under a fixed light and a procedural albedo — plus, with ``gloss`` k_s > 0, a Blinn–Phong
highlight k_s max(n·h, 0)^40 (h halfway between the light and the direction to the camera) that moves over
the object from view to view — and stored as RGBA with alpha = the exact silhouette, so masks come with the
capture.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.images import write_png
from strata.core.outputs import atomic_path

BOX_HALF = np.array([0.6, 0.35, 0.4])
TUNNEL_RADIUS = 0.18
SPHERE_CENTRE = np.array([0.0, 0.0, 0.55])
SPHERE_RADIUS = 0.3


def object_sdf(p: np.ndarray) -> np.ndarray:
    """Signed distance (negative inside) of the demo object at points (n, 3)."""
    q = np.abs(p) - BOX_HALF
    box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    tunnel = np.hypot(p[:, 0], p[:, 2]) - TUNNEL_RADIUS  # a cylinder along y
    sphere = np.linalg.norm(p - SPHERE_CENTRE, axis=1) - SPHERE_RADIUS
    return np.minimum(np.maximum(box, -tunnel), sphere)


def turntable_cameras(views: int = 32, size: tuple[int, int] = (320, 240), distance: float = 3.2) -> list[Camera]:
    """Views on two rings (elevations 15° and 45°) looking at the origin, z up."""
    width, height = size
    K = intrinsics(1.3 * width, width, height)
    cameras = []
    for k in range(views):
        elevation = math.radians(15.0 if k % 2 == 0 else 45.0)
        azimuth = 2 * math.pi * k / views
        eye = distance * np.array([math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation),
                                   math.sin(elevation)])
        cameras.append(look_at(eye, np.zeros(3), np.array([0.0, 0.0, 1.0]), K, width, height, f"view_{k:03d}.png"))
    return cameras


def render_view(camera: Camera, light: np.ndarray | None = None, iterations: int = 160,
                gloss: float = 0.0) -> np.ndarray:
    """RGBA uint8 image of the object by sphere tracing; alpha is 255 exactly where the ray hits."""
    light = np.array([0.4, -0.5, 0.8]) if light is None else np.asarray(light, dtype=np.float64)
    light = light / np.linalg.norm(light)
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    origin, dirs = camera.pixel_to_ray(np.stack([u.ravel(), v.ravel()], axis=1))
    t = np.full(len(dirs), np.linalg.norm(origin) - 1.5)
    hit = np.zeros(len(dirs), dtype=bool)
    active = np.ones(len(dirs), dtype=bool)
    closest = np.full(len(dirs), np.inf)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        d = object_sdf(origin + t[idx, None] * dirs[idx])
        closest[idx] = np.minimum(closest[idx], d)
        t[idx] += d
        done = d < 1e-5
        hit[idx[done]] = True
        active[idx[done | (t[idx] > np.linalg.norm(origin) + 1.5)]] = False
    # A ray grazing a flat face creeps along it with tiny steps and runs out of iterations: it touches the
    # object, so it counts as a hit (else the silhouette would get false background slivers).
    hit |= active & (closest < 1e-3)
    p = origin + t[hit, None] * dirs[hit]
    eps = 1e-4
    normal = np.stack([object_sdf(p + eps * e) - object_sdf(p - eps * e) for e in np.eye(3)], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    stripes = 0.5 + 0.5 * np.sign(np.sin(12.0 * p[:, 2]) * np.sin(12.0 * p[:, 0] + 3.0 * p[:, 1]))
    albedo = np.where(stripes[:, None] > 0.5, [0.75, 0.45, 0.2], [0.25, 0.45, 0.7])
    linear = albedo * (0.2 + 0.8 * np.clip(normal @ light, 0.0, None))[:, None]
    if gloss > 0:
        half = light - dirs[hit]  # −d points from the surface toward the camera
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        lit = normal @ light > 0
        linear = linear + gloss * np.where(lit, np.clip(np.einsum("ij,ij->i", normal, half), 0, None) ** 40, 0)[:, None]
    rgba = np.zeros((len(dirs), 4), dtype=np.uint8)
    rgba[hit, :3] = linear_to_srgb8(linear)
    rgba[hit, 3] = 255
    return rgba.reshape(camera.height, camera.width, 4)


def write_synthetic_capture(dest: str | os.PathLike, views: int = 32, size: tuple[int, int] = (320, 240),
                            progress=None, gloss: float = 0.0) -> Path:
    """Write the demo object's capture as a native folder (RGBA images, masks, cameras.json)."""
    dest = Path(dest)
    cameras = turntable_cameras(views, size)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        for cam in cameras:
            rgba = render_view(cam, gloss=gloss)
            write_png(tmp / "images" / cam.name, rgba)
            write_png(tmp / "masks" / cam.name, rgba[:, :, 3] >= 128)
            if progress is not None:
                progress()
        (tmp / "cameras.json").write_text(json.dumps([c.to_dict() for c in cameras], indent=1))
    return dest
