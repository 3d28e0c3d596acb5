"""A synthetic light stage: one fixed camera, many distant (or point) lights, a relief, a matte and a chrome sphere.

Made from nothing, for relighting benchmarks and tests (held-out lights against basis count, thesis §4.7.1),
for checking light estimation (:mod:`strata.capture.light_estimation`) against the true directions, and,
with point lights, for near-light rectification (:mod:`strata.model.near_lights`).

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

**Near (point) lights** (``render_light_stage(p, point_light=True)``; ``write_light_stage_capture(...,
dome_radius=R)`` puts them at ``p = R·l``, a dome centred on the relief). Positions are in the *relief
frame*: the surface frame with its origin at the centre of the relief's rectangle on the plane h = 0 and
its unit the rectangle's longer side, ``L = max(W, H)`` for a W×H px relief: the frame of
:func:`strata.model.relightable.image_quad` for an image cropped to the relief. Relief texel (row r, col c)
is the point ``x = ((c + ½ − W/2)/L, (H/2 − r − ½)/L, h(c, r)/L)`` (:func:`relief_points`), so the relief's
height counts too. It sees the light from ``l(x) = (p − x)/|p − x|`` (in the shading, the half vector and
the soft shadow, whose march follows each texel's own direction) with irradiance ``E |p|²/|p − x|²``:
``E`` at the centre. Each sphere is lit as a whole from its centre (on the plane h = 0), with that point's
direction and irradiance. Distant lights render exactly as before.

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
spheres' circles (pixel centres at integers) and the rendering constants; with a dome radius also
``dome_radius``, ``relief_unit_px`` (L) and the relief-frame ``surface_positions``, while ``lights.json``
holds the nominal directions l (the directions from the relief's centre).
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


def relief_points(width: int, height: int, relief: np.ndarray | None = None) -> np.ndarray:
    """Surface points (H×W×3) of a W×H px relief in the relief frame (see the module docstring): texel (row r,
    col c) at ``((c + ½ − W/2)/L, (H/2 − r − ½)/L, h(c, r)/L)``, ``L = max(W, H)``; ``relief`` (H×W, pixels)
    gives the heights h, none puts every point on the plate's plane z = 0."""
    scale = float(max(width, height))
    rows, cols = np.mgrid[:height, :width].astype(np.float64)
    z = np.zeros((height, width)) if relief is None else np.asarray(relief, dtype=np.float64)
    return np.stack([(cols + 0.5 - width / 2.0) / scale, (height / 2.0 - rows - 0.5) / scale, z / scale], -1)


def relief_frame_point(layout: dict, col: float, row: float) -> np.ndarray:
    """The relief-frame point (on the plate's plane z = 0) of the full image's pixel coordinate (col, row)."""
    c0, r0, c1, r1 = layout["relief"]
    scale = float(max(c1 - c0, r1 - r0))
    return np.array([(col - c0 + 0.5 - (c1 - c0) / 2.0) / scale, ((r1 - r0) / 2.0 - (row - r0) - 0.5) / scale, 0.0])


def check_position(position: np.ndarray, field: str = "position") -> np.ndarray:
    """A point light's relief-frame position as float64 (3,): finite and above the plate (z > 0)."""
    p = np.asarray(position, dtype=np.float64)
    if p.shape != (3,):
        raise InputError("light stage", field, f"expected a 3-vector, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError("light stage", field, f"contains a non-finite number: {p.tolist()}")
    if not p[2] > 0.0:
        raise InputError("light stage", field, f"z = {p[2]:.6g}: a point light must be above the plate (z > 0)")
    return p


def point_shadow_visibility(height: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """:func:`shadow_visibility` with a light direction per texel (h×w×3, surface frame): each texel marches
    along its own direction, as far as its own rise needs."""
    lx, ly, lz = lights[..., 0], lights[..., 1], lights[..., 2]
    sigma = np.hypot(lx, ly)
    overhead = sigma < 1e-6
    sig = np.where(overhead, 1.0, sigma)
    rise = lz / sig
    dc, dr = lx / sig, -ly / sig
    rows, cols = np.mgrid[:height.shape[0], :height.shape[1]].astype(np.float64)
    theta = math.radians(LIGHT_RADIUS_DEG)
    span = height.max() - height.min()
    limit = np.where(overhead, 0.0,
                     np.ceil(np.minimum(span / np.maximum(rise, 1e-12), float(sum(height.shape)))))
    vis = np.ones_like(height)
    for t in range(1, int(limit.max()) + 1 if limit.size else 1):
        excess = _bilinear(height, cols + t * dc, rows + t * dr) - height - t * rise
        seen = np.clip(0.5 - excess * sig * sig / (t * 2.0 * theta), 0.0, 1.0)
        vis = np.where(t <= limit, np.minimum(vis, seen), vis)
    return vis


def _unit_and_falloff(position: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions from ``points`` (..., 3) toward a point light, and its irradiance relative to the
    relief centre's, ``|p|²/|p − x|²``."""
    to = position - points
    dist2 = (to * to).sum(-1)
    return to / np.sqrt(dist2)[..., None], float(position @ position) / dist2


def _relief_surface(w: int, h: int) -> tuple[np.ndarray, ...]:
    """The relief's height field, unit normals (h×w×3, surface frame) and materials (see :func:`_materials`)."""
    relief = relief_height(w, h)
    dh_drow, dh_dcol = np.gradient(relief)
    n = np.stack([-dh_dcol, dh_drow, np.ones_like(relief)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return (relief, n, *_materials(w, h))


def render_light_stage(light: np.ndarray, size: tuple[int, int] = (256, 192), *,
                       point_light: bool = False) -> np.ndarray:
    """Linear RGB image (H×W×3, clipped to [0, 1]) of the scene under one surface-frame light direction, or,
    with ``point_light``, under a point light at the relief-frame position ``light`` (module docstring)."""
    if point_light:
        return _render_point_light(check_position(light), size)
    width, height = size
    layout = scene_layout(width, height)
    light = np.asarray(light, dtype=np.float64)
    light = light / np.linalg.norm(light)
    image = np.zeros((height, width, 3))
    c0, r0, c1, r1 = layout["relief"]
    relief, n, albedo, ks, shininess = _relief_surface(c1 - c0, r1 - r0)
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


def _render_point_light(position: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """:func:`render_light_stage` under a point light at a relief-frame ``position`` (z > 0)."""
    width, height = size
    layout = scene_layout(width, height)
    image = np.zeros((height, width, 3))
    c0, r0, c1, r1 = layout["relief"]
    relief, n, albedo, ks, shininess = _relief_surface(c1 - c0, r1 - r0)
    light, falloff = _unit_and_falloff(position, relief_points(c1 - c0, r1 - r0, relief))
    half = light + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    ndl = np.clip((n * light).sum(-1), 0.0, None)
    spec = ks * np.clip((n * half).sum(-1), 0.0, None) ** shininess * (ndl > 0)
    vis = point_shadow_visibility(relief, light)
    direct = IRRADIANCE * (falloff * vis)[..., None] * (albedo * ndl[..., None] + spec[..., None])
    image[r0:r1, c0:c1] = direct + AMBIENT * albedo

    theta = math.radians(LIGHT_RADIUS_DEG)
    for name in ("matte", "chrome"):
        circle = layout[name]
        d, scale = _unit_and_falloff(position, relief_frame_point(layout, circle["cx"], circle["cy"]))
        box, n, inside = _sphere_samples(circle, SUPERSAMPLE)
        if name == "matte":
            shade = MATTE_ALBEDO * (IRRADIANCE * scale * np.clip(n @ d, 0.0, None) + AMBIENT)
        else:
            mirror = 2.0 * n[..., 2:3] * n - np.array([0.0, 0.0, 1.0])
            source = scale * math.pi * IRRADIANCE / (2.0 * math.pi * (1.0 - math.cos(theta)))
            sky = 0.03 + 0.05 * np.clip(mirror[..., 1], 0.0, None)
            shade = CHROME_REFLECTANCE * np.where(mirror @ d > math.cos(theta), source, sky)
        image[box] = (shade * inside).mean(-1)[..., None]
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
                              progress: Callable[[], None] | None = None, *,
                              dome_radius: float | None = None) -> Path:
    """Render the light stage and write it as a native capture folder at ``dest`` (atomically).

    Images ``train_###.png`` then ``test_###.png``; ``masks/`` (the relief, same stems), ``cameras.json``,
    ``lights.json`` (camera frame) and ``light_stage.json`` (split, true directions, circles). With
    ``dome_radius`` R (relief frame units, see the module docstring) every light is a point at ``R·l`` on a
    dome centred on the relief; ``lights.json`` keeps the nominal directions l and ``light_stage.json``
    adds the positions.
    """
    if train < MIN_TRAIN:
        raise InputError("light stage", "train", f"{train} training lights: need at least {MIN_TRAIN}")
    if test < 1:
        raise InputError("light stage", "test", f"{test} held-out lights: need at least 1")
    if dome_radius is not None and not (math.isfinite(dome_radius) and dome_radius > 0):
        raise InputError("light stage", "dome_radius", f"expected a positive finite radius, got {dome_radius}")
    width, height = (int(s) for s in size)
    layout = scene_layout(width, height)
    train_dirs, test_dirs = light_directions(train, test, seed)
    names = [f"train_{i:03d}.png" for i in range(train)] + [f"test_{i:03d}.png" for i in range(test)]
    dirs = np.concatenate([train_dirs, test_dirs])
    camera_dirs = dirs * np.array([1.0, -1.0, -1.0])
    positions = None if dome_radius is None else float(dome_radius) * dirs
    K = intrinsics(float(width), width, height)
    mask = relief_mask((width, height))
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        cameras, lights = [], []
        for k, (name, d, cd) in enumerate(zip(names, dirs, camera_dirs, strict=True)):
            image = render_light_stage(d, (width, height)) if positions is None else \
                render_light_stage(positions[k], (width, height), point_light=True)
            write_png(tmp / "images" / name, linear_to_srgb8(image))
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
        if positions is not None:
            c0, r0, c1, r1 = layout["relief"]
            info.update({"dome_radius": float(dome_radius), "relief_unit_px": max(c1 - c0, r1 - r0),
                         "surface_positions": positions.tolist()})
        (tmp / INFO_FILE).write_text(json.dumps(info, indent=1))
    return dest
