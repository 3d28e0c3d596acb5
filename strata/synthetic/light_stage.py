"""A synthetic light stage: one fixed camera, many distant lights, a relief with a matte and a chrome sphere.

Made from nothing, for relighting benchmarks and tests (held-out lights against basis count, thesis §4.7.1)
and for checking light estimation (:mod:`strata.capture.light_estimation`) against the true directions.

**Frame and camera.** The surface frame has x right, y up, z toward the camera; the camera is orthographic,
looking down −z, image column = x, image row = −y (one pixel = one unit of length), so the view direction
is ``v = (0, 0, 1)`` everywhere. Directions written to ``lights.json`` are in the brief's camera frame,
``(l_x, −l_y, −l_z)`` of the surface-frame ``l``. ``cameras.json`` gets one identity camera per image
(``R = I``, ``t = 0``, focal length = image width, principal point at the centre) as a stand-in, since
the native layout has no orthographic camera.

**Lights.** ``n = train + test`` directions on a Fibonacci spiral over the cap of the upper hemisphere with
elevation ≥ 15°: ``z_k = z₀ + (1 − z₀)(k + ½)/n`` (``z₀ = sin 15°``, equal-area steps), azimuth
``φ_k = k·γ + φ₀`` with the golden angle ``γ = π(3 − √5)`` and ``φ₀`` drawn from ``seed``. The ``test`` held-out
lights are the spiral indices ``round(linspace)`` spread over the whole range (so over all elevations);
the rest are the training lights. Every light has irradiance ``E`` and angular radius ``θ_s`` (3°).

**Relief.** A height field ``h(col, row)`` (pixels) on a rectangle: Gaussian bumps ``A exp(−|p − c|²/2σ²)``,
grooves ``−A exp(−d²/2w²)`` (``d`` the distance to a segment), a ripple, all windowed to zero at the
rectangle's border. The normal is ``n ∝ (−∂h/∂x, −∂h/∂y, 1) = (−∂h/∂col, ∂h/∂row, 1)`` from central
differences. Three materials in bands with wavy borders, each with a spatially varying colour:

* Lambertian: ``c = ρ(p) E max(n·l, 0)``;
* glossy Blinn–Phong: ``c = ρ(p) E max(n·l, 0) + k_s E (n·h)^s [n·l > 0]`` with ``h = (l + v)/|l + v|``,
  ``k_s = 0.35``, ``s = 60``;
* dark rough: the same with ``ρ`` about 0.1, ``k_s = 0.04``, ``s = 6``;

times the cast-shadow visibility below, plus an ambient ``0.02 ρ``.

**Cast shadows (soft).** A pixel ``p`` is tested along the light's horizontal direction ``d = (l_x, −l_y)/σ``
(image axes, ``σ = √(l_x² + l_y²)``): at horizontal distance ``t`` the light ray is at height
``h(p) + t l_z/σ``; an occluder ``e = h(q) − h(p) − t l_z/σ`` above it at ``q = p + t d`` subtends the angle
``α ≈ e σ²/t`` over the ray, and the visibility of the light's disc is ``min_t clip(½ − α/(2θ_s), 0, 1)``
(a penumbra as wide as the light; bilinear ``h``, unit steps in ``t``, ``h = 0`` off the relief).

**Spheres** (right of the relief, radius ``r`` px; pixel ``(x, y)`` sees ``n = (u, −w, √(1 − u² − w²))``
with ``u = (x − cx)/r``, ``w = (y − cy)/r``), each supersampled 4×4 per pixel:

* matte: Lambertian, grey albedo 0.7, plus the ambient term;
* chrome: reflectance 0.8 of the mirror direction ``r = 2(n·v)n − v``: where ``∠(r, l) < θ_s`` it sees the
  light, of radiance ``π E / Ω`` (``Ω = 2π(1 − cos θ_s)``, so a white Lambertian facing the light shows
  ``E``), far above full scale, so the highlight saturates every pixel its disc touches; elsewhere a dim
  sky, ``0.03 + 0.05 max(r_y, 0)``.

Values are clipped to [0, 1] (the sensor) and written sRGB-encoded 8-bit. ``masks/`` holds the relief's
rectangle for every image, and ``light_stage.json`` the split, the true directions (both frames), the
spheres' circles (pixel centres at integers) and the rendering constants.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from strata.core.camera import Camera, intrinsics
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path

INFO_FILE = "light_stage.json"
MIN_ELEVATION_DEG = 15.0
LIGHT_RADIUS_DEG = 3.0
IRRADIANCE = 0.8
AMBIENT = 0.02
MATTE_ALBEDO = 0.7
CHROME_REFLECTANCE = 0.8
SUPERSAMPLE = 4
MIN_TRAIN = 6


def spiral_directions(train: int, test: int, seed: int, elevations_deg: tuple[float, float]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (train×3, test×3) on a Fibonacci spiral over the cap between two elevations, equal-area
    steps in z; the held-out ones spread over the whole spiral (see the module docstring)."""
    n = train + test
    z0, z1 = (math.sin(math.radians(e)) for e in elevations_deg)
    k = np.arange(n)
    z = z0 + (z1 - z0) * (k + 0.5) / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0)) + np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    s = np.sqrt(1.0 - z * z)
    dirs = np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)
    held = np.zeros(n, dtype=bool)
    if test:
        held[np.round(np.linspace(0, n - 1, test)).astype(int)] = True
    return dirs[~held], dirs[held]


def light_directions(train: int, test: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Surface-frame unit directions (train×3, test×3) on the elevation ≥ 15° cap (see the module docstring)."""
    return spiral_directions(train, test, seed, (MIN_ELEVATION_DEG, 90.0))


def scene_layout(width: int, height: int) -> dict:
    """Pixel rectangles of the relief (left) and the two spheres' circles (stacked on the right)."""
    margin = max(2, round(0.03 * min(width, height)))
    r = min((height - 3 * margin) / 4.0, 0.18 * width)
    cx = width - margin - r - 0.5
    relief = (margin, margin, int(cx - r - 2 * margin), height - margin)  # col0, row0, col1, row1 (exclusive)
    if relief[2] - relief[0] < 16 or relief[3] - relief[1] < 16 or r < 8:
        raise InputError("light stage", "size", f"{width}×{height} is too small for the relief and spheres")
    return {"relief": relief,
            "matte": {"cx": cx, "cy": margin + r - 0.5, "r": r},
            "chrome": {"cx": cx, "cy": height - margin - r - 0.5, "r": r}}


def relief_height(w: int, h: int) -> np.ndarray:
    """The relief's height field (h×w, in pixels) over its rectangle: bumps, grooves and a ripple."""
    y, x = np.mgrid[:h, :w].astype(np.float64)
    u, v = x / w, y / h
    s = 0.6 * min(w, h)
    height = np.zeros((h, w))
    for cu, cv, amp, sig in ((0.25, 0.25, 0.14, 0.10), (0.7, 0.3, 0.10, 0.07), (0.45, 0.7, 0.16, 0.13),
                             (0.8, 0.8, 0.08, 0.05), (0.15, 0.75, 0.06, 0.04)):
        height += amp * s * np.exp(-((x - cu * w) ** 2 + (y - cv * h) ** 2) / (2 * (sig * s) ** 2))
    for (au, av), (bu, bv), amp, wid in (((0.05, 0.5), (0.95, 0.45), 0.05, 0.02),
                                         ((0.55, 0.05), (0.35, 0.95), 0.04, 0.015)):
        a, b = np.array([au * w, av * h]), np.array([bu * w, bv * h])
        ab = b - a
        t = np.clip(((x - a[0]) * ab[0] + (y - a[1]) * ab[1]) / (ab @ ab), 0.0, 1.0)
        d2 = (x - a[0] - t * ab[0]) ** 2 + (y - a[1] - t * ab[1]) ** 2
        height -= amp * s * np.exp(-d2 / (2 * (wid * s) ** 2))
    height += 0.012 * s * np.sin(2 * np.pi * (6 * u + 2 * v)) * (u > 0.62)
    window = np.clip(np.minimum.reduce([u, 1 - u, v, 1 - v]) / 0.06, 0.0, 1.0)
    return height * (window * window * (3 - 2 * window))


MATERIALS = ("lambertian", "glossy", "rough")


def material_labels(w: int, h: int) -> np.ndarray:
    """Per texel of a w×h relief: the index into :data:`MATERIALS` (three vertical bands with wavy borders)."""
    y, x = np.mgrid[:h, :w].astype(np.float64)
    band = x / w + 0.05 * np.sin(2 * np.pi * 2 * y / h)
    return np.digitize(band, [0.38, 0.68])


def _materials(w: int, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per texel: albedo (h×w×3), specular weight k_s and exponent s of its material."""
    y, x = np.mgrid[:h, :w].astype(np.float64)
    u, v = x / w, y / h
    labels = material_labels(w, h)
    lambert, glossy = labels == 0, labels == 1
    checker = (np.floor(6 * u) + np.floor(6 * v)) % 2
    albedo = np.empty((h, w, 3))
    albedo[lambert] = np.stack([0.55 + 0.2 * v, 0.45 + 0.15 * checker, 0.25 + 0.3 * u], -1)[lambert]
    albedo[glossy] = np.stack([0.5 + 0.1 * np.cos(8 * v), 0.15 + 0.1 * v, 0.12 + 0.05 * checker], -1)[glossy]
    rough = ~(lambert | glossy)
    albedo[rough] = np.stack([0.08 + 0.04 * v, 0.1 + 0.03 * checker, 0.14 - 0.04 * v], -1)[rough]
    ks = np.where(lambert, 0.0, np.where(glossy, 0.35, 0.04))
    shininess = np.where(glossy, 60.0, 6.0)
    return albedo, ks, shininess


def _bilinear(field: np.ndarray, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``field`` at (cols, rows), 0 outside it."""
    h, w = field.shape
    padded = np.pad(field, 1)
    c = np.clip(cols + 1.0, 0.0, w + 1.0 - 1e-9)
    r = np.clip(rows + 1.0, 0.0, h + 1.0 - 1e-9)
    c0, r0 = np.floor(c).astype(int), np.floor(r).astype(int)
    fc, fr = c - c0, r - r0
    c1, r1 = np.minimum(c0 + 1, w + 1), np.minimum(r0 + 1, h + 1)
    return ((1 - fr) * ((1 - fc) * padded[r0, c0] + fc * padded[r0, c1])
            + fr * ((1 - fc) * padded[r1, c0] + fc * padded[r1, c1]))


def shadow_visibility(height: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Soft cast-shadow visibility in [0, 1] of a light (surface frame) over the height field."""
    sigma = math.hypot(light[0], light[1])
    if sigma < 1e-6:
        return np.ones_like(height)
    rise = light[2] / sigma
    dc, dr = light[0] / sigma, -light[1] / sigma
    rows, cols = np.mgrid[:height.shape[0], :height.shape[1]].astype(np.float64)
    theta = math.radians(LIGHT_RADIUS_DEG)
    vis = np.ones_like(height)
    steps = math.ceil(min((height.max() - height.min()) / rise, float(sum(height.shape))))
    for t in range(1, steps + 1):
        excess = _bilinear(height, cols + t * dc, rows + t * dr) - height - t * rise
        vis = np.minimum(vis, np.clip(0.5 - excess * sigma * sigma / (t * 2.0 * theta), 0.0, 1.0))
    return vis


def _sphere_samples(circle: dict, supersample: int) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray]:
    """The sphere's bounding box, its sub-pixel normals (surface frame, rows×cols×S²×3) and coverage mask."""
    cx, cy, r = circle["cx"], circle["cy"], circle["r"]
    c0, c1 = math.floor(cx - r), math.ceil(cx + r) + 1
    r0, r1 = math.floor(cy - r), math.ceil(cy + r) + 1
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    ys = np.arange(r0, r1)[:, None, None, None] + offsets[None, None, :, None]
    xs = np.arange(c0, c1)[None, :, None, None] + offsets[None, None, None, :]
    u, w = np.broadcast_arrays((xs - cx) / r, (ys - cy) / r)
    inside = u * u + w * w < 1.0
    n = np.stack([u, -w, np.sqrt(np.clip(1.0 - u * u - w * w, 0.0, None))], -1)
    shape = (r1 - r0, c1 - c0, supersample * supersample)
    return (slice(r0, r1), slice(c0, c1)), n.reshape(*shape, 3), inside.reshape(shape)


def render_light_stage(light: np.ndarray, size: tuple[int, int] = (256, 192)) -> np.ndarray:
    """Linear RGB image (H×W×3, clipped to [0, 1]) of the scene under one surface-frame light direction."""
    width, height = size
    layout = scene_layout(width, height)
    light = np.asarray(light, dtype=np.float64)
    light = light / np.linalg.norm(light)
    image = np.zeros((height, width, 3))
    c0, r0, c1, r1 = layout["relief"]
    relief = relief_height(c1 - c0, r1 - r0)
    dh_drow, dh_dcol = np.gradient(relief)
    n = np.stack([-dh_dcol, dh_drow, np.ones_like(relief)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    albedo, ks, shininess = _materials(c1 - c0, r1 - r0)
    half = light + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    ndl = np.clip(n @ light, 0.0, None)
    spec = ks * np.clip(n @ half, 0.0, None) ** shininess * (ndl > 0)
    direct = IRRADIANCE * (albedo * ndl[..., None] + spec[..., None]) * shadow_visibility(relief, light)[..., None]
    image[r0:r1, c0:c1] = direct + AMBIENT * albedo

    box, n, inside = _sphere_samples(layout["matte"], SUPERSAMPLE)
    matte = MATTE_ALBEDO * (IRRADIANCE * np.clip(n @ light, 0.0, None) + AMBIENT)
    image[box] = (matte * inside).mean(-1)[..., None]

    box, n, inside = _sphere_samples(layout["chrome"], SUPERSAMPLE)
    mirror = 2.0 * n[..., 2:3] * n - np.array([0.0, 0.0, 1.0])
    theta = math.radians(LIGHT_RADIUS_DEG)
    source = math.pi * IRRADIANCE / (2.0 * math.pi * (1.0 - math.cos(theta)))
    seen = np.where(mirror @ light > math.cos(theta), source, 0.03 + 0.05 * np.clip(mirror[..., 1], 0.0, None))
    image[box] = (CHROME_REFLECTANCE * seen * inside).mean(-1)[..., None]
    return np.clip(image, 0.0, 1.0)


def relief_mask(size: tuple[int, int] = (256, 192)) -> np.ndarray:
    """Boolean H×W image of the relief's rectangle."""
    width, height = size
    c0, r0, c1, r1 = scene_layout(width, height)["relief"]
    mask = np.zeros((height, width), dtype=bool)
    mask[r0:r1, c0:c1] = True
    return mask


def write_light_stage_capture(dest: str | os.PathLike, train: int = 64, test: int = 16,
                              size: tuple[int, int] = (256, 192), seed: int = 0,
                              progress: Callable[[], None] | None = None) -> Path:
    """Render the light stage and write it as a native capture folder at ``dest`` (atomically).

    Images ``train_###.png`` then ``test_###.png``; ``masks/`` (the relief, same stems), ``cameras.json``,
    ``lights.json`` (camera frame) and ``light_stage.json`` (split, true directions, circles).
    """
    if train < MIN_TRAIN:
        raise InputError("light stage", "train", f"{train} training lights: need at least {MIN_TRAIN}")
    if test < 1:
        raise InputError("light stage", "test", f"{test} held-out lights: need at least 1")
    width, height = (int(s) for s in size)
    layout = scene_layout(width, height)
    train_dirs, test_dirs = light_directions(train, test, seed)
    names = [f"train_{i:03d}.png" for i in range(train)] + [f"test_{i:03d}.png" for i in range(test)]
    dirs = np.concatenate([train_dirs, test_dirs])
    camera_dirs = dirs * np.array([1.0, -1.0, -1.0])
    K = intrinsics(float(width), width, height)
    mask = relief_mask((width, height))
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        cameras, lights = [], []
        for name, d, cd in zip(names, dirs, camera_dirs, strict=True):
            write_png(tmp / "images" / name, linear_to_srgb8(render_light_stage(d, (width, height))))
            write_png(tmp / "masks" / name, mask)
            cameras.append(Camera(K, np.eye(3), np.zeros(3), width, height, name).to_dict())
            lights.append({"file": name, "direction": cd.tolist(), "intensity": 1.0})
            if progress is not None:
                progress()
        (tmp / "cameras.json").write_text(json.dumps(cameras, indent=1))
        (tmp / "lights.json").write_text("[\n" + ",\n".join(json.dumps(e) for e in lights) + "\n]\n")
        info = {"train": names[:train], "test": names[train:],
                "surface_directions": dirs.tolist(), "camera_directions": camera_dirs.tolist(),
                "spheres": {"matte": layout["matte"], "chrome": layout["chrome"]},
                "relief": dict(zip(("col0", "row0", "col1", "row1"), layout["relief"], strict=True)),
                "light_radius_deg": LIGHT_RADIUS_DEG, "min_elevation_deg": MIN_ELEVATION_DEG,
                "cast_shadows": True, "projection": "orthographic", "seed": seed}
        (tmp / INFO_FILE).write_text(json.dumps(info, indent=1))
    return dest
