"""Occlusion-aware warping of photos into a mesh's texture space (thesis §6.1.2).

**Texel → surface.** The atlased mesh is rasterized in texture space: vertex (u, v) goes to texel coordinates
(u W − ½, v H − ½), seen by an identity camera, so texel (i, j) is covered by the triangle containing its
centre ((i + ½)/W, (j + ½)/H), and its barycentrics give the surface point X and the interpolated normal n.

**Visibility per view.** The mesh's depth map from camera c is rasterized (:mod:`strata.core.rasterize`).
A texel's point X is seen by c when all of these hold:

* it projects inside the image;
* its triangle faces the camera, n_f·(C − X) > 0 (the face normal n_f: on a decimated visual hull the
  interpolated normal can point the other way);
* its depth z matches the depth buffer at the nearest pixel, z ≤ z_buf + τ·D + 1.5 (z/f) tan θ. Here D is
  the mesh's bounding-box diagonal, and the last term is the depth change across one pixel at incidence θ;
* the nearest pixel is inside the photo's silhouette, eroded by one pixel, so background colour at the
  silhouette's edge never enters the texture.

**Sampling.** The photo is linearized (sRGB → linear) and sampled bilinearly. Where a texel covers many
photo pixels (footprint ρ = (f/z)·√(cos θ)/t photo pixels per texel, t the atlas's texels per unit), the
sample comes from level ⌊log₂ ρ⌋ of a pyramid of 2× box reductions, so the texel averages its footprint
instead of aliasing. ρ² is the number of photo pixels the texel covers; its sum over the views is the texel's
``coverage``, the weight of a camera-space fit (:mod:`strata.model.dynamic_texture`). The texel's weight is
cos θ = n_f·(C − X)/|C − X| (grazing views count less), 0 where unseen.

For surface texels that no view sees, the result names the nearest seen surface point (in 3D), whose
observations :meth:`ViewTextures.filled` lends them. The space between charts is filled after fitting by
:func:`fill_gutters`.

The view's direction, for the dynamic texture's look-up table, is from the mesh's bounding-box centre toward
the camera centre in the mesh's (world) frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from strata.core.camera import Camera
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize
from strata.model.view_textures import ViewTextures


@dataclass(frozen=True)
class WarpConfig:
    """Depth tolerance τ (fraction of the bounding-box diagonal) and silhouette erosion (pixels)."""

    depth_tolerance: float = 0.005
    erode: int = 1


@dataclass(frozen=True, eq=False)
class SurfaceMap:
    """Per texel of an H×W texture: ``valid`` (H, W), and for valid texels (in row-major order) the surface
    ``points`` (n, 3), unit face normals ``face_normals`` (n, 3), the ``texel`` flat indices (n,), and the
    ``face`` (n,) and barycentrics ``bary`` (n, 3) of the texel centre in it."""

    valid: np.ndarray
    points: np.ndarray
    face_normals: np.ndarray
    texel: np.ndarray
    face: np.ndarray
    bary: np.ndarray


def surface_map(mesh: TriangleMesh, size: tuple[int, int]) -> SurfaceMap:
    """Which surface point each texel centre of an H×W atlas texture holds."""
    h, w = size
    flat = np.column_stack([mesh.uvs[:, 0] * w - 0.5, mesh.uvs[:, 1] * h - 0.5, np.ones(len(mesh.uvs))])
    identity = Camera(np.eye(3), np.eye(3), np.zeros(3), w, h)
    raster = rasterize(flat, mesh.faces, identity)
    texel = np.flatnonzero(raster.mask.reshape(-1))
    face = raster.face.reshape(-1)[texel]
    b12 = raster.bary.reshape(-1, 2)[texel].astype(np.float64)
    bary = np.column_stack([1 - b12.sum(axis=1), b12])
    corners = mesh.faces[face]
    p = mesh.positions.astype(np.float64)
    points = np.einsum("ni,nij->nj", bary, p[corners])
    fn = np.cross(p[corners[:, 1]] - p[corners[:, 0]], p[corners[:, 2]] - p[corners[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
    return SurfaceMap(raster.mask, points, fn, texel, face, bary)


def _pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    out = [image]
    for _ in range(levels):
        prev = out[-1]
        h, w = prev.shape[0] // 2 * 2, prev.shape[1] // 2 * 2
        if h < 2 or w < 2:
            break
        out.append(prev[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)))
    return out


def bilinear_at(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples (n, C) of an H×W×C image at pixel coordinates (pixel centres at integers), clamped."""
    h, w = image.shape[:2]
    x, y = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0, y0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0)), np.minimum(np.floor(y).astype(np.int64),
                                                                                  max(h - 2, 0))
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    return (top * (1 - fy) + (image[y1, x0] * (1 - fx) + image[y1, x1] * fx) * fy).astype(np.float32)


def warp_view(photo: np.ndarray, silhouette: np.ndarray, camera: Camera, mesh: TriangleMesh, surface: SurfaceMap,
              texels_per_unit: float, config: WarpConfig = WarpConfig()
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sRGB 8-bit photo (H×W×3) → its texture (n valid texels × 3, linear RGB), weights (n,) and the photo
    pixels each seen texel covers (n,): its projected area ρ² (0 where unseen)."""
    lo, hi = mesh.bounds()
    diagonal = float(np.linalg.norm(hi - lo))
    depth = rasterize(mesh.positions, mesh.faces, camera).depth
    pixels, z = camera.project(surface.points)
    to_camera = camera.centre - surface.points
    distance = np.linalg.norm(to_camera, axis=1)
    # the face normal, not the interpolated one: on a decimated hull the two can disagree in sign
    cos = np.einsum("ij,ij->i", surface.face_normals, to_camera) / distance
    facing = cos > 0
    u, v = pixels[:, 0], pixels[:, 1]
    inside = (u >= 0) & (u <= camera.width - 1) & (v >= 0) & (v <= camera.height - 1) & (z > 0)
    inside &= np.isfinite(u) & np.isfinite(v)
    iu = np.clip(np.rint(np.nan_to_num(u)), 0, camera.width - 1).astype(np.int64)
    iv = np.clip(np.rint(np.nan_to_num(v)), 0, camera.height - 1).astype(np.int64)
    focal = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    sin = np.sqrt(np.maximum(1 - np.clip(cos, 0, 1) ** 2, 0))
    slope = 1.5 * (z / focal) * sin / np.maximum(cos, 0.05)
    seen_mask = silhouette if config.erode == 0 else ndimage.binary_erosion(silhouette, iterations=config.erode)
    visible = inside & facing & (cos > 0) & (z <= depth[iv, iu] + config.depth_tolerance * diagonal + slope)
    visible &= seen_mask[iv, iu]
    linear = srgb_to_linear(photo[..., :3] / 255.0).astype(np.float32)
    footprint = (focal / np.maximum(z, 1e-12)) * np.sqrt(np.clip(cos, 1e-6, 1)) / texels_per_unit
    level = np.clip(np.floor(np.log2(np.maximum(footprint, 1.0))), 0, 8).astype(np.int64)
    pyramid = _pyramid(linear, int(level[visible].max(initial=0)))
    colour = np.zeros((len(z), 3), np.float32)
    for lvl, image in enumerate(pyramid):
        pick = np.flatnonzero(visible & (np.minimum(level, len(pyramid) - 1) == lvl))
        if len(pick) == 0:
            continue
        scale = 2.0 ** -lvl
        colour[pick] = bilinear_at(image, (u[pick] + 0.5) * scale - 0.5, (v[pick] + 0.5) * scale - 0.5)
    return (colour, np.where(visible, np.clip(cos, 0, 1), 0.0).astype(np.float32),
            np.where(visible, footprint ** 2, 0.0).astype(np.float32))


def warp_views(photos: Callable[[int], np.ndarray], silhouettes: Sequence[np.ndarray], cameras: Sequence[Camera],
               mesh: TriangleMesh, size: tuple[int, int], texels_per_unit: float, config: WarpConfig = WarpConfig(),
               progress: Callable[[int], object] | None = None, *, surface: SurfaceMap | None = None
               ) -> ViewTextures:
    """Warp every view (``photos(i)`` sRGB 8-bit, its silhouette and camera) into the atlas texture.

    ``surface`` (optional) is the texel → surface map to warp through instead of ``mesh``'s own: e.g. the
    points of a displaced surface over a base's atlas, with the scan's normals (the scan route,
    :mod:`strata.model.scan_model`); ``mesh`` is then only the occluder of the visibility test."""
    surface = surface_map(mesh, size) if surface is None else surface
    h, w = size
    textures = np.zeros((len(cameras), h * w, 3), np.float32)
    weights = np.zeros((len(cameras), h * w), np.float32)
    coverage = np.zeros(h * w, np.float64)
    lo, hi = mesh.bounds()
    centre = (lo + hi) / 2.0
    for i, camera in enumerate(cameras):
        colour, weight, area = warp_view(photos(i), silhouettes[i], camera, mesh, surface, texels_per_unit, config)
        textures[i, surface.texel], weights[i, surface.texel] = colour, weight
        coverage[surface.texel] += area
        if not weight.any():
            raise InputError(camera.name or f"view {i}", "visibility", "this view sees none of the mesh")
        if progress is not None:
            progress(1)
    directions = np.array([c.centre - centre for c in cameras])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return ViewTextures(textures.reshape(len(cameras), h, w, 3), weights.reshape(len(cameras), h, w), directions,
                        tuple(c.name for c in cameras), _nearest_seen(weights, surface, h * w),
                        coverage.reshape(h, w).astype(np.float32))


def _nearest_seen(weights: np.ndarray, surface: SurfaceMap, texels: int) -> np.ndarray:
    """For each surface texel no view sees (under the object, in deep folds of the hull), the nearest seen
    surface texel in 3D: its neighbours in texture space may belong to another chart, so 3D is the
    meaningful neighbourhood. −1 elsewhere."""
    fill = np.full(texels, -1, np.int64)
    seen = (weights[:, surface.texel] > 0).any(axis=0)
    if seen.any() and not seen.all():
        _, nearest = cKDTree(surface.points[seen]).query(surface.points[~seen])
        fill[surface.texel[~seen]] = surface.texel[np.flatnonzero(seen)[nearest]]
    return fill


def fill_gutters(image: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Every invalid texel takes the value of the nearest valid one (so bilinear sampling at chart borders and
    box-filtered chroma never blend in the empty space between charts)."""
    if valid.all() or not valid.any():
        return image
    _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return image[ri, ci]


def texels_per_unit_of(cameras: Sequence[Camera], centre: np.ndarray) -> float:
    """Median photo pixels per unit length at ``centre``: f/z over the views (the footprint the texture needs)."""
    z = np.array([c.to_camera(np.asarray(centre, np.float64)[None])[0, 2] for c in cameras])
    f = np.array([0.5 * (c.K[0, 0] + c.K[1, 1]) for c in cameras])
    if not (z > 0).all():
        raise InputError("cameras", "centre", "the object's centre is behind a camera")
    return float(np.median(f / z))
