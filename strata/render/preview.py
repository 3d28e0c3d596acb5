"""Quick looks at a mesh: flat Lambert shading by face normals, and contact sheets of pictures.

A visible face with unit normal n (turned toward the camera, so either winding reads as a lit surface) gets
the linear radiance ρ·(a + (1 - a)·max(0, n·l)), l the unit direction from the surface toward the light,
ρ the albedo and a the ambient fraction; the result is sRGB-encoded for display (IEC 61966-2-1:
12.92·c for c ≤ 0.0031308, else 1.055·c^(1/2.4) - 0.055). Empty pixels show a neutral grey background.
"""

from __future__ import annotations

import math

import numpy as np

from strata.core.camera import Camera
from strata.core.colour import linear_to_srgb8
from strata.core.rasterize import rasterize

BACKGROUND = (128, 128, 128)
ALBEDO = 0.8
AMBIENT = 0.15
# Default light in camera coordinates: above and to the left of the camera (y points down), toward the viewer.
_HEADLIGHT = np.array([-0.4, -0.6, -1.0]) / math.sqrt(0.16 + 0.36 + 1.0)


def shade(vertices: np.ndarray, faces: np.ndarray, camera: Camera, light_dir: np.ndarray | None = None) -> np.ndarray:
    """H×W×3 uint8 picture of the mesh; ``light_dir`` is a world direction toward the light (default: headlight)."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces)
    raster = rasterize(V, F, camera)
    if light_dir is None:
        light = camera.R.T @ _HEADLIGHT
    else:
        light = np.asarray(light_dir, dtype=np.float64).reshape(3)
        light = light / np.linalg.norm(light)
    out = np.empty((camera.height, camera.width, 3), dtype=np.uint8)
    out[:] = BACKGROUND
    visible = np.unique(raster.face[raster.mask])
    if len(visible) == 0:
        return out
    v0, v1, v2 = (V[F[visible, k]] for k in range(3))
    normals = np.cross(v1 - v0, v2 - v0)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), np.finfo(float).tiny)
    facing = np.einsum("ij,ij->i", normals, camera.centre - v0)
    normals[facing < 0] *= -1
    radiance = ALBEDO * (AMBIENT + (1 - AMBIENT) * np.clip(normals @ light, 0.0, None))
    lut = np.zeros(len(F), dtype=np.uint8)
    lut[visible] = linear_to_srgb8(radiance)
    out[raster.mask] = lut[raster.face[raster.mask], None]
    return out


def contact_sheet(images: list[np.ndarray], cols: int, gap: int = 4) -> np.ndarray:
    """Tile pictures row by row, ``cols`` per row, into one H×W×3 uint8 image on the background colour.

    Accepts bool masks (white on black), grey H×W or H×W×1, RGB and RGBA (alpha dropped) uint8 pictures;
    every cell has the size of the largest picture and holds its picture at the top left.
    """
    if not images:
        raise ValueError("contact_sheet needs at least one image")
    if cols < 1:
        raise ValueError(f"cols must be positive, got {cols}")
    rgb = [_as_rgb(im) for im in images]
    cell_h = max(im.shape[0] for im in rgb)
    cell_w = max(im.shape[1] for im in rgb)
    cols = min(cols, len(rgb))
    rows = -(-len(rgb) // cols)
    sheet = np.empty((rows * cell_h + (rows + 1) * gap, cols * cell_w + (cols + 1) * gap, 3), dtype=np.uint8)
    sheet[:] = BACKGROUND
    for k, im in enumerate(rgb):
        y = gap + (k // cols) * (cell_h + gap)
        x = gap + (k % cols) * (cell_w + gap)
        sheet[y:y + im.shape[0], x:x + im.shape[1]] = im
    return sheet


def _as_rgb(image: np.ndarray) -> np.ndarray:
    im = np.asarray(image)
    if im.dtype == bool:
        im = im.astype(np.uint8) * 255
    if im.dtype != np.uint8:
        raise ValueError(f"contact_sheet takes uint8 or bool pictures, got {im.dtype}")
    if im.ndim == 2:
        im = im[:, :, None]
    if im.ndim != 3 or im.shape[2] not in (1, 3, 4):
        raise ValueError(f"expected an H×W, H×W×1, H×W×3 or H×W×4 picture, got shape {im.shape}")
    return np.repeat(im, 3, axis=2) if im.shape[2] == 1 else im[:, :, :3]
