"""A synthetic planar-relief capture: a nearly flat plate with fine relief, seen from many directions.

Made from nothing, for the planar view-variation experiment (thesis §4.7.2, Fig. 4.5): a view-dependent
dynamic texture on one quad against flat texture mapping, on held-out views
(:mod:`strata.model.planar_texture`).

**Plate.** World frame = plate frame: x right, y up, the plate in z = 0 facing +z. The textured square is
[−1, 1]²; a flat grey border runs out to ``|x|, |y| ≤ BOARD``. The relief is
:func:`strata.synthetic.light_stage.relief_height` (bumps, grooves, a ripple, windowed to zero at the square's
border) scaled so its highest point is at ``z = relief`` (0.05 by default; grooves go below 0). All surface
quantities live on one N×N grid of texel size τ = 2·BOARD/N over the board, texel (row r, col c) centred at
x = −BOARD + (c + ½)τ, y = BOARD − (r + ½)τ, so image column = x and image row = −y as in the light stage.
The normal is n ∝ (−∂h/∂x, −∂h/∂y, 1) by central differences.

**Markers.** Four flat matte discs of radius ``MARKER_RADIUS`` centred on the square's corners (the relief
is zero there): saturated blue at (−1, +1), the texture's top-left, which fixes the orientation, and
saturated red at the other three.

**Materials.** A painted albedo ρ (beige with teal checks, dark rings and stripes; no saturated red or blue,
so only the markers look like markers) and Blinn–Phong gloss: a band of clear coat (k_s = 0.35, s = 50)
across the square, a faint sheen (k_s = 0.03, s = 8) elsewhere and none on the markers:

    c = ρ (E max(n·l, 0) V + A) + k_s E (n·h)^s [n·l > 0] V,    h = (l + v)/|l + v|,

with a fixed distant light l (elevation ``LIGHT_ELEVATION_DEG``, azimuth ``LIGHT_AZIMUTH_DEG``), irradiance
E, ambient A, v the unit vector from the surface point toward the camera, and V the soft cast-shadow
visibility of the light over the relief (:func:`strata.synthetic.light_stage.shadow_visibility`, computed once
on the grid since the light is fixed). Only the specular term depends on the view.

**Cameras.** ``n = train + test`` view directions on a Fibonacci spiral over elevations 25°–85°
(``z_k = sin 25° + (sin 85° − sin 25°)(k + ½)/n``, azimuth ``k γ + φ₀``, γ the golden angle, φ₀ from the
seed); the ``test`` held-out views are the spiral indices ``round(linspace)`` over the whole range. Each
camera sits at distance ``DISTANCE`` along its direction and looks at the origin, image up toward +z.

**Rendering** (ray marching, :func:`trace`). Each pixel is sampled at ``SUPERSAMPLE``² points. A ray
``C + t d`` is clipped to the slab ``h_min − ε ≤ z ≤ h_max + ε`` (ε = 10⁻⁶, so even a flat plate lies strictly
inside) and marched in steps of τ/2 measured horizontally; h is bilinear on the grid (0 off the board). The
first step where ``z(t) ≤ h(x(t), y(t))`` brackets the hit, which ``SECANT_STEPS`` secant steps on
``f(t) = z(t) − h`` refine; rays that miss the board see the background. The surface maps are sampled
bilinearly at the hit. So the relief occludes itself (parallax), casts shadows and shows its gloss, all
consistently. Values are clipped to [0, 1] and written sRGB-encoded 8-bit.

Files: a native capture (``images/``, ``cameras.json``), ``corners.json`` (per image, the true pixels of the
four corners, in the order (−1, +1), (+1, +1), (+1, −1), (−1, −1): the texture's top-left, top-right,
bottom-right, bottom-left), ``split.json`` (``{"train": [...], "test": [...]}``) and ``planar_relief.json``
(the constants).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numba import njit, prange

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path
from strata.synthetic.light_stage import relief_height, shadow_visibility, spiral_directions

CORNERS_FILE = "corners.json"
SPLIT_FILE = "split.json"
INFO_FILE = "planar_relief.json"
PLATE_CORNERS = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])  # texture TL, TR, BR, BL
BOARD = 1.2
GRID = 480
RELIEF = 0.05
MARKER_RADIUS = 0.1
RED = (0.75, 0.03, 0.03)
BLUE = (0.03, 0.06, 0.75)
BORDER_ALBEDO = (0.35, 0.35, 0.33)
BACKGROUND = (0.04, 0.04, 0.05)
LIGHT_ELEVATION_DEG = 55.0
LIGHT_AZIMUTH_DEG = 30.0
IRRADIANCE = 0.9
AMBIENT = 0.05
ELEVATIONS_DEG = (25.0, 85.0)
DISTANCE = 4.0
FOCAL_PER_HEIGHT = 1.1  # focal length in units of the image height
SUPERSAMPLE = 2
SECANT_STEPS = 4
MIN_TRAIN = 6


def light_direction() -> np.ndarray:
    """The fixed distant light (unit, plate frame)."""
    el, az = math.radians(LIGHT_ELEVATION_DEG), math.radians(LIGHT_AZIMUTH_DEG)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def view_directions(train: int, test: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Unit plate-frame directions toward the cameras (train×3, test×3), see the module docstring."""
    return spiral_directions(train, test, seed, ELEVATIONS_DEG)


def view_camera(direction: np.ndarray, size: tuple[int, int], name: str = "") -> Camera:
    """The camera at ``DISTANCE`` along ``direction`` looking at the plate's centre, image up toward +z."""
    width, height = size
    K = intrinsics(FOCAL_PER_HEIGHT * height, width, height)
    return look_at(DISTANCE * np.asarray(direction, np.float64), np.zeros(3), np.array([0.0, 0.0, 1.0]), K,
                   width, height, name)


@dataclass(frozen=True, eq=False)
class Plate:
    """The plate's surface on the N×N board grid: height (world units), the view-independent radiance
    ρ(E max(n·l, 0) V + A) (N×N×3), and per texel the normal, k_s, shininess and visibility V (N×N×3 each,
    the last three stacked)."""

    height: np.ndarray
    diffuse: np.ndarray
    normal: np.ndarray
    gloss: np.ndarray
    light: np.ndarray

    @property
    def texel(self) -> float:
        return 2.0 * BOARD / self.height.shape[0]


def _grid_xy(n: int) -> tuple[np.ndarray, np.ndarray]:
    tau = 2.0 * BOARD / n
    c = -BOARD + (np.arange(n) + 0.5) * tau
    return np.meshgrid(c, -c)  # x (columns), y (rows, descending)


def albedo(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The painted albedo (…×3, linear) at plate points: the pattern inside [−1, 1]², markers, border."""
    inside = (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0)
    checker = (np.floor(4 * (x + 1)) + np.floor(4 * (y + 1))) % 2
    r = np.hypot(x + 0.2, y - 0.1)
    ring = np.cos(2 * np.pi * 3.0 * r) > 0.85
    stripe = np.abs(((x - 0.6 * y) * 5.0) % 2.0 - 1.0) < 0.12
    beige = np.stack([0.55 + 0.1 * x, 0.45 + 0.05 * y, 0.28 + 0.0 * x], -1)
    teal = np.stack([0.12 + 0.0 * x, 0.38 + 0.08 * y, 0.32 - 0.05 * x], -1)
    paint = np.where(checker[..., None] > 0, teal, beige)
    paint = np.where((ring | stripe)[..., None], np.array([0.07, 0.08, 0.06]), paint)
    out = np.where(inside[..., None], paint, np.asarray(BORDER_ALBEDO))
    marker = marker_index(x, y)
    out = np.where((marker == 0)[..., None], np.asarray(BLUE), out)
    return np.where((marker > 0)[..., None], np.asarray(RED), out)


def marker_index(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per plate point: the index into :data:`PLATE_CORNERS` of the marker disc it lies on, or −1."""
    index = np.full(np.shape(x), -1)
    for i, (cx, cy) in enumerate(PLATE_CORNERS):
        index[np.hypot(x - cx, y - cy) < MARKER_RADIUS] = i
    return index


def make_plate(relief: float = RELIEF, grid: int = GRID, gloss: bool = True) -> Plate:
    """The plate's surface maps (see :class:`Plate`); ``relief`` 0 gives a flat plate, ``gloss`` False a matte one."""
    if not 0.0 <= relief <= 0.2:
        raise InputError("planar relief", "relief", f"height {relief} outside [0, 0.2]")
    n = grid
    tau = 2.0 * BOARD / n
    inner = round(2.0 / tau)
    start = (n - inner) // 2
    relief_grid = relief_height(inner, inner)
    height = np.zeros((n, n))
    height[start:start + inner, start:start + inner] = relief * relief_grid / relief_grid.max()
    dh_drow, dh_dcol = np.gradient(height / tau)
    normal = np.stack([-dh_dcol, dh_drow, np.ones_like(height)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = light_direction()
    visibility = shadow_visibility(height / tau, light)
    x, y = _grid_xy(n)
    rho = albedo(x, y)
    ndl = np.clip(normal @ light, 0.0, None)
    diffuse = rho * (IRRADIANCE * ndl * visibility + AMBIENT)[..., None]
    coat = (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0) & (np.abs(x + 0.5 * y - 0.15) < 0.45) if gloss else \
        np.zeros_like(x, dtype=bool)
    ks = np.where(coat, 0.35, 0.03 if gloss else 0.0) * (ndl > 0) * (marker_index(x, y) < 0)
    shininess = np.where(coat, 50.0, 8.0)
    stacked = np.stack([ks, shininess, visibility], -1)
    return Plate(height.astype(np.float32), diffuse.astype(np.float32), normal.astype(np.float32),
                 stacked.astype(np.float32), light)


@njit(cache=True, inline="always")
def _height_at(height: np.ndarray, x: float, y: float, board: float, tau: float) -> float:
    """Bilinear height at plate point (x, y); 0 off the board."""
    n = height.shape[0]
    if x < -board or x > board or y < -board or y > board:
        return 0.0
    c = min(max((x + board) / tau - 0.5, 0.0), n - 1.0)
    r = min(max((board - y) / tau - 0.5, 0.0), n - 1.0)
    c0 = min(math.floor(c), n - 2)
    r0 = min(math.floor(r), n - 2)
    fc, fr = c - c0, r - r0
    return ((1 - fr) * ((1 - fc) * height[r0, c0] + fc * height[r0, c0 + 1])
            + fr * ((1 - fc) * height[r0 + 1, c0] + fc * height[r0 + 1, c0 + 1]))


@njit(cache=True, parallel=True)
def _march(origin: np.ndarray, dirs: np.ndarray, height: np.ndarray, board: float, secant: int) -> np.ndarray:
    """First hits (n, 3) of rays origin + t dirs[i] with the height field; NaN for rays that miss the board."""
    n_rays = dirs.shape[0]
    tau = 2.0 * board / height.shape[0]
    h_lo, h_hi = min(height.min(), 0.0) - 1e-6, max(height.max(), 0.0) + 1e-6  # strictly above and below
    out = np.full((n_rays, 3), np.nan)
    for i in prange(n_rays):
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        if dz >= 0.0:
            continue
        t0 = (h_hi - origin[2]) / dz
        t1 = (h_lo - origin[2]) / dz
        t0 = max(t0, 0.0)
        speed = math.sqrt(dx * dx + dy * dy)
        dt = 0.5 * tau / speed if speed > 1e-12 else t1 - t0
        steps = max(1, math.ceil((t1 - t0) / dt))
        dt = (t1 - t0) / steps
        t_prev = t0
        f_prev = origin[2] + t0 * dz - _height_at(height, origin[0] + t0 * dx, origin[1] + t0 * dy, board, tau)
        if f_prev <= 0.0:
            continue  # the camera is inside the relief
        for s in range(1, steps + 1):
            t = t0 + s * dt
            f = origin[2] + t * dz - _height_at(height, origin[0] + t * dx, origin[1] + t * dy, board, tau)
            if f <= 0.0:
                a, fa, b, fb = t_prev, f_prev, t, f
                for _ in range(secant):
                    m = a + (b - a) * fa / (fa - fb)
                    fm = origin[2] + m * dz - _height_at(height, origin[0] + m * dx, origin[1] + m * dy, board, tau)
                    if fm > 0.0:
                        a, fa = m, fm
                    else:
                        b, fb = m, fm
                    if fa - fb <= 0.0:
                        break
                th = a + (b - a) * fa / (fa - fb) if fa - fb > 0.0 else b
                x, y = origin[0] + th * dx, origin[1] + th * dy
                if abs(x) <= board and abs(y) <= board:
                    out[i, 0], out[i, 1], out[i, 2] = x, y, origin[2] + th * dz
                break
            t_prev, f_prev = t, f
    return out


def pixel_rays(camera: Camera, supersample: int = SUPERSAMPLE) -> np.ndarray:
    """Unit world directions (H·W·S², 3) of the rays through S×S sub-pixel points of every pixel (row-major)."""
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    rows = np.arange(camera.height)[:, None, None, None] + offsets[None, None, :, None]
    cols = np.arange(camera.width)[None, :, None, None] + offsets[None, None, None, :]
    u, v = np.broadcast_arrays(cols, rows)
    return camera.pixel_to_ray(np.stack([u.ravel(), v.ravel()], 1))[1]


def trace(camera: Camera, plate: Plate, supersample: int = SUPERSAMPLE) -> np.ndarray:
    """First hit points (H·W·S², 3) of the camera's sub-pixel rays with the plate (NaN where they miss)."""
    return _march(camera.centre, np.ascontiguousarray(pixel_rays(camera, supersample)),
                  np.ascontiguousarray(plate.height, np.float64), BOARD, SECANT_STEPS)


def sample_grid(grid: np.ndarray, x: np.ndarray, y: np.ndarray, tau: float) -> np.ndarray:
    """Bilinear samples (n, C) of an N×N×C float32 board grid at plate points (clamped to the edge)."""
    n, width = x.size, 1024  # OpenCV's maps must be under 2¹⁵ wide: lay the points out in rows of 1024
    if n == 0:
        return np.zeros((0, grid.shape[2] if grid.ndim == 3 else 1), np.float32)
    cols = np.zeros(-(-n // width) * width, np.float32)
    rows = np.zeros_like(cols)
    cols[:n], rows[:n] = (x + BOARD) / tau - 0.5, (BOARD - y) / tau - 0.5
    out = cv2.remap(grid, cols.reshape(-1, width), rows.reshape(-1, width), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(len(cols), -1)[:n]


def render_view(camera: Camera, plate: Plate, supersample: int = SUPERSAMPLE) -> np.ndarray:
    """Linear RGB image (H×W×3 float32, clipped to [0, 1]) of the plate seen by ``camera``."""
    hits = trace(camera, plate, supersample)
    hit = np.isfinite(hits[:, 0])
    colour = np.empty((len(hits), 3), dtype=np.float32)
    colour[:] = BACKGROUND
    p = hits[hit]
    tau = plate.texel
    diffuse = sample_grid(plate.diffuse, p[:, 0], p[:, 1], tau)
    normal = sample_grid(plate.normal, p[:, 0], p[:, 1], tau)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    ks, shininess, visibility = sample_grid(plate.gloss, p[:, 0], p[:, 1], tau).T
    view = camera.centre - p
    half = view / np.linalg.norm(view, axis=1, keepdims=True) + plate.light
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    spec = ks * IRRADIANCE * np.clip(np.einsum("ni,ni->n", normal, half), 0.0, None) ** shininess * visibility
    colour[hit] = diffuse + spec[:, None]
    image = colour.reshape(camera.height, camera.width, supersample * supersample, 3).mean(axis=2)
    return np.clip(image, 0.0, 1.0)


def corner_pixels(camera: Camera) -> np.ndarray:
    """The four corners' pixels (4×2), in :data:`PLATE_CORNERS` order."""
    return camera.project(np.column_stack([PLATE_CORNERS, np.zeros(4)]))[0]


def write_planar_relief_capture(dest: str | os.PathLike, train: int = 60, test: int = 12,
                                size: tuple[int, int] = (320, 240), seed: int = 0, relief: float = RELIEF,
                                gloss: bool = True, progress: Callable[[], None] | None = None) -> Path:
    """Render the plate from every view and write the capture folder at ``dest`` (atomically).

    Images ``train_###.png`` then ``test_###.png``, ``cameras.json``, ``corners.json``, ``split.json`` and
    ``planar_relief.json`` (see the module docstring).
    """
    if train < MIN_TRAIN:
        raise InputError("planar relief", "train", f"{train} training views: need at least {MIN_TRAIN}")
    if test < 0:
        raise InputError("planar relief", "test", f"{test} held-out views: need at least 0")
    width, height = (int(s) for s in size)
    if width < 32 or height < 24:
        raise InputError("planar relief", "size", f"{width}×{height} is too small (need at least 32×24)")
    plate = make_plate(relief, gloss=gloss)
    train_dirs, test_dirs = view_directions(train, test, seed)
    names = [f"train_{i:03d}.png" for i in range(train)] + [f"test_{i:03d}.png" for i in range(test)]
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        cameras, corners = [], {}
        for name, d in zip(names, np.concatenate([train_dirs, test_dirs]), strict=True):
            camera = view_camera(d, (width, height), name)
            write_png(tmp / "images" / name, linear_to_srgb8(render_view(camera, plate)))
            cameras.append(camera.to_dict())
            corners[name] = corner_pixels(camera).tolist()
            if progress is not None:
                progress()
        (tmp / "cameras.json").write_text("[\n" + ",\n".join(json.dumps(c) for c in cameras) + "\n]\n")
        (tmp / CORNERS_FILE).write_text(json.dumps(corners, indent=1))
        (tmp / SPLIT_FILE).write_text(json.dumps({"train": names[:train], "test": names[train:]}, indent=1))
        info = {"plate_corners": PLATE_CORNERS.tolist(), "board": BOARD, "relief": relief, "gloss": gloss,
                "marker_radius": MARKER_RADIUS, "light_direction": light_direction().tolist(),
                "elevations_deg": list(ELEVATIONS_DEG), "distance": DISTANCE, "supersample": SUPERSAMPLE,
                "seed": seed}
        (tmp / INFO_FILE).write_text(json.dumps(info, indent=1))
    return dest
