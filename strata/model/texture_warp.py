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
observations :meth:`ViewTextures.filled` lends them (deep inside large unseen regions of large atlases, a near
one: :func:`nearest_seen`).

A view's texels are warped a chunk at a time (:data:`WARP_CHUNK`) from a compact texel → surface map
(:class:`TexelFaces`), each on its own, so the result does not depend on the chunks; the photo is linearized
through a 256-entry table (the same values). The space between charts is filled after fitting by
:func:`fill_gutters`.

The view's direction, for the dynamic texture's look-up table, is from the mesh's bounding-box centre toward
the camera centre in the mesh's (world) frame.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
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

# Surface texels warped at once: the per-texel temporaries of a view (projections, depths, tests) take about
# WARP_BYTES_PER_TEXEL bytes a texel, so a 4096² atlas's 13 M texels are warped in chunks of this many.
WARP_CHUNK = 1 << 20
WARP_BYTES_PER_TEXEL = 200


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

    def __len__(self) -> int:
        return len(self.texel)

    def chunk(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Points and face normals of texels [start, stop)."""
        return self.points[start:stop], self.face_normals[start:stop]

    def points_of(self, select: np.ndarray) -> np.ndarray:
        """The points (k, 3) of the texels where ``select`` (n,) bool."""
        return self.points[select]


@dataclass(frozen=True, eq=False)
class TexelFaces:
    """The texel → surface map of an atlased mesh, compact: per valid texel its flat index ``texel``, its
    ``face`` and its rasterized barycentrics ``b12`` (b_1, b_2, float32), 16 bytes a texel where a
    :class:`SurfaceMap` holds 88 (a 4096² atlas: 0.2 GB against 1.1 GB). Points and face normals come a chunk
    at a time from the same arithmetic, so they are the surface map's to the bit."""

    valid: np.ndarray
    texel: np.ndarray
    face: np.ndarray
    b12: np.ndarray
    positions: np.ndarray  # (v, 3) float64
    faces: np.ndarray
    normals: np.ndarray  # (f, 3) unit face normals

    def __len__(self) -> int:
        return len(self.texel)

    def bary(self, start: int, stop: int) -> np.ndarray:
        b12 = self.b12[start:stop].astype(np.float64)
        return np.column_stack([1 - b12.sum(axis=1), b12])

    def chunk(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Points and face normals of texels [start, stop)."""
        face = self.face[start:stop]
        return (np.einsum("ni,nij->nj", self.bary(start, stop), self.positions[self.faces[face]]),
                self.normals[face])

    def points_of(self, select: np.ndarray) -> np.ndarray:
        """The points (k, 3) of the texels where ``select`` (n,) bool, computed a chunk at a time."""
        out = np.empty((int(np.count_nonzero(select)), 3))
        at = 0
        for s in range(0, len(self), WARP_CHUNK):
            pick = select[s:s + WARP_CHUNK]
            points = self.chunk(s, s + len(pick))[0][pick]
            out[at:at + len(points)] = points
            at += len(points)
        return out

    def full(self) -> SurfaceMap:
        n = len(self)
        points, normals, bary = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        for s in range(0, n, WARP_CHUNK):
            e = min(s + WARP_CHUNK, n)
            (points[s:e], normals[s:e]), bary[s:e] = self.chunk(s, e), self.bary(s, e)
        return SurfaceMap(self.valid, points, normals, self.texel, self.face, bary)


def texel_faces(mesh: TriangleMesh, size: tuple[int, int]) -> TexelFaces:
    """Which face, at which barycentrics, each texel centre of an H×W atlas texture holds."""
    h, w = size
    flat = np.column_stack([mesh.uvs[:, 0] * w - 0.5, mesh.uvs[:, 1] * h - 0.5, np.ones(len(mesh.uvs))])
    identity = Camera(np.eye(3), np.eye(3), np.zeros(3), w, h)
    raster = rasterize(flat, mesh.faces, identity)
    texel = np.flatnonzero(raster.mask.reshape(-1))
    p = mesh.positions.astype(np.float64)
    corners = p[mesh.faces]
    fn = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
    return TexelFaces(raster.mask, texel, raster.face.reshape(-1)[texel], raster.bary.reshape(-1, 2)[texel], p,
                      mesh.faces, fn)


def surface_map(mesh: TriangleMesh, size: tuple[int, int]) -> SurfaceMap:
    """Which surface point each texel centre of an H×W atlas texture holds."""
    return texel_faces(mesh, size).full()


def _extend_pyramid(pyramid: list[np.ndarray], levels: int) -> None:
    """Add 2× box reductions to ``pyramid`` (level 0 first) until it has ``levels`` + 1 levels or the last is
    too small to halve."""
    while len(pyramid) <= levels:
        prev = pyramid[-1]
        h, w = prev.shape[0] // 2 * 2, prev.shape[1] // 2 * 2
        if h < 2 or w < 2:
            break
        pyramid.append(prev[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)))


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


# sRGB 8-bit code → linear value (what srgb_to_linear(code / 255) gives, looked up instead of computed in float64).
_SRGB8_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0)


def _linear_photo(photo: np.ndarray) -> np.ndarray:
    rgb = photo[..., :3]
    if rgb.dtype == np.uint8:
        return _SRGB8_TO_LINEAR[rgb]
    return srgb_to_linear(rgb / 255.0).astype(np.float32)


def warp_view(photo: np.ndarray, silhouette: np.ndarray, camera: Camera, mesh: TriangleMesh,
              surface: SurfaceMap | TexelFaces,
              texels_per_unit: float, config: WarpConfig = WarpConfig(), chunk: int = WARP_CHUNK
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sRGB 8-bit photo (H×W×3) → its texture (n valid texels × 3, linear RGB), weights (n,) and the photo
    pixels each seen texel covers (n,): its projected area ρ² (0 where unseen). The texels are taken ``chunk``
    at a time (each on its own, so the result does not depend on it)."""
    lo, hi = mesh.bounds()
    diagonal = float(np.linalg.norm(hi - lo))
    depth = rasterize(mesh.positions, mesh.faces, camera).depth
    seen_mask = silhouette if config.erode == 0 else ndimage.binary_erosion(silhouette, iterations=config.erode)
    linear = _linear_photo(photo)
    # levels are added as texels ask for them: the same images as building them all up to the deepest one first
    pyramid = [linear]
    n = len(surface)
    colour = np.zeros((n, 3), np.float32)
    weight, area = np.zeros(n, np.float32), np.zeros(n, np.float32)
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        colour[s:e], weight[s:e], area[s:e] = _warp_texels(*surface.chunk(s, e), camera, depth, seen_mask, pyramid,
                                                           texels_per_unit, config.depth_tolerance * diagonal)
    return colour, weight, area


def _warp_texels(points: np.ndarray, face_normals: np.ndarray, camera: Camera, depth: np.ndarray,
                 seen_mask: np.ndarray, pyramid: list[np.ndarray], texels_per_unit: float, tolerance: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pixels, z = camera.project(points)
    to_camera = camera.centre - points
    distance = np.linalg.norm(to_camera, axis=1)
    # the face normal, not the interpolated one: on a decimated hull the two can disagree in sign
    cos = np.einsum("ij,ij->i", face_normals, to_camera) / distance
    facing = cos > 0
    u, v = pixels[:, 0], pixels[:, 1]
    inside = (u >= 0) & (u <= camera.width - 1) & (v >= 0) & (v <= camera.height - 1) & (z > 0)
    inside &= np.isfinite(u) & np.isfinite(v)
    iu = np.clip(np.rint(np.nan_to_num(u)), 0, camera.width - 1).astype(np.int64)
    iv = np.clip(np.rint(np.nan_to_num(v)), 0, camera.height - 1).astype(np.int64)
    focal = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    sin = np.sqrt(np.maximum(1 - np.clip(cos, 0, 1) ** 2, 0))
    slope = 1.5 * (z / focal) * sin / np.maximum(cos, 0.05)
    visible = inside & facing & (cos > 0) & (z <= depth[iv, iu] + tolerance + slope)
    visible &= seen_mask[iv, iu]
    footprint = (focal / np.maximum(z, 1e-12)) * np.sqrt(np.clip(cos, 1e-6, 1)) / texels_per_unit
    level = np.clip(np.floor(np.log2(np.maximum(footprint, 1.0))), 0, 8).astype(np.int64)
    _extend_pyramid(pyramid, int(level[visible].max(initial=0)))
    colour = np.zeros((len(z), 3), np.float32)
    for lvl, image in enumerate(pyramid):
        pick = np.flatnonzero(visible & (np.minimum(level, len(pyramid) - 1) == lvl))
        if len(pick) == 0:
            continue
        scale = 2.0 ** -lvl
        colour[pick] = bilinear_at(image, (u[pick] + 0.5) * scale - 0.5, (v[pick] + 0.5) * scale - 0.5)
    return (colour, np.where(visible, np.clip(cos, 0, 1), 0.0).astype(np.float32),
            np.where(visible, footprint ** 2, 0.0).astype(np.float32))


def warped(photos: Callable[[int], np.ndarray], silhouettes: Sequence[np.ndarray], cameras: Sequence[Camera],
           mesh: TriangleMesh, surface: SurfaceMap | TexelFaces, texels_per_unit: float,
           config: WarpConfig = WarpConfig(), progress: Callable[[int], object] | None = None
           ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each view warped in turn (:func:`warp_view`: colours, weights and areas over the surface texels), one
    photo decoded at a time; a view that sees none of the mesh is an :class:`InputError`."""
    for i, camera in enumerate(cameras):
        colour, weight, area = warp_view(photos(i), silhouettes[i], camera, mesh, surface, texels_per_unit, config)
        if not weight.any():
            raise InputError(camera.name or f"view {i}", "visibility", "this view sees none of the mesh")
        yield colour, weight, area
        if progress is not None:
            progress(1)


def view_directions(cameras: Sequence[Camera], mesh: TriangleMesh) -> np.ndarray:
    """Unit vectors (m, 3) from the mesh's bounding-box centre toward each camera centre."""
    lo, hi = mesh.bounds()
    directions = np.array([c.centre - (lo + hi) / 2.0 for c in cameras])
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)


def warp_views(photos: Callable[[int], np.ndarray], silhouettes: Sequence[np.ndarray], cameras: Sequence[Camera],
               mesh: TriangleMesh, size: tuple[int, int], texels_per_unit: float, config: WarpConfig = WarpConfig(),
               progress: Callable[[int], object] | None = None, *, surface: SurfaceMap | None = None
               ) -> ViewTextures:
    """Warp every view (``photos(i)`` sRGB 8-bit, its silhouette and camera) into the atlas texture, all held
    together (:mod:`strata.model.view_store` keeps them out of memory instead).

    ``surface`` (optional) is the texel → surface map to warp through instead of ``mesh``'s own: e.g. the
    points of a displaced surface over a base's atlas, with the scan's normals (the scan route,
    :mod:`strata.model.scan_model`); ``mesh`` is then only the occluder of the visibility test."""
    surface = surface_map(mesh, size) if surface is None else surface
    h, w = size
    textures = np.zeros((len(cameras), h * w, 3), np.float32)
    weights = np.zeros((len(cameras), h * w), np.float32)
    coverage = np.zeros(h * w, np.float64)
    for i, (colour, weight, area) in enumerate(warped(photos, silhouettes, cameras, mesh, surface, texels_per_unit,
                                                      config, progress)):
        textures[i, surface.texel], weights[i, surface.texel] = colour, weight
        coverage[surface.texel] += area
    return ViewTextures(textures.reshape(len(cameras), h, w, 3), weights.reshape(len(cameras), h, w),
                        view_directions(cameras, mesh), tuple(c.name for c in cameras),
                        nearest_seen((weights[:, surface.texel] > 0).any(axis=0), surface, h * w, 1 / texels_per_unit),
                        coverage.reshape(h, w).astype(np.float32))


# Seen points a search for the nearest one of an unseen texel indexes in full, and the size of the regular
# subsample that far texels search past that (see nearest_seen).
NEAREST_POINTS = 200_000
FAR_POINTS = 20_000


def nearest_seen(seen: np.ndarray, surface: SurfaceMap | TexelFaces, texels: int, spacing: float) -> np.ndarray:
    """For each surface texel no view sees (``seen`` (n,) False: under the object, in deep folds of the hull),
    the flat index of the nearest seen surface texel in 3D: its neighbours in texture space may belong to
    another chart, so 3D is the meaningful neighbourhood. −1 elsewhere (of ``texels``).

    With more than :data:`NEAREST_POINTS` seen texels (s of them), each unseen one within r = 2·√k·``spacing``
    of a seen one (``spacing``: the texels' size on the surface; k = ⌈s / :data:`FAR_POINTS`⌉) gets its nearest
    exactly, and the others the nearest of every k-th seen texel: a k-d tree's search from deep inside a large
    unseen region visits every leaf near the seen region's edge, which at 4096² took over an hour. A far texel
    then borrows from a point about one subsample spacing (√k texels, r/2) farther than the nearest at most."""
    fill = np.full(texels, -1, np.int64)
    if seen.any() and not seen.all():
        points, queries = surface.points_of(seen), surface.points_of(~seen)
        tree = cKDTree(points)
        if len(points) <= NEAREST_POINTS:
            _, nearest = tree.query(queries, workers=-1)
        else:
            step = -(-len(points) // FAR_POINTS)
            _, nearest = tree.query(queries, distance_upper_bound=2 * np.sqrt(step) * spacing, workers=-1)
            far = nearest == len(points)
            nearest[far] = cKDTree(points[::step]).query(queries[far], workers=-1)[1] * step
        fill[surface.texel[~seen]] = surface.texel[np.flatnonzero(seen)[nearest]]
    return fill


def fill_gutters(image: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Every invalid texel takes the value of the nearest valid one (so bilinear sampling at chart borders and
    box-filtered chroma never blend in the empty space between charts)."""
    source = gutter_sources(valid)
    return image if source is None else image[source]


def gutter_sources(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per texel of an H×W mask, the (row, column) of the nearest valid texel (itself where valid), as index
    arrays for ``image[rows, cols]``; None where nothing is to fill (all valid, or none)."""
    if valid.all() or not valid.any():
        return None
    return tuple(ndimage.distance_transform_edt(~valid, return_distances=False, return_indices=True))


def texels_per_unit_of(cameras: Sequence[Camera], centre: np.ndarray) -> float:
    """Median photo pixels per unit length at ``centre``: f/z over the views (the footprint the texture needs)."""
    z = np.array([c.to_camera(np.asarray(centre, np.float64)[None])[0, 2] for c in cameras])
    f = np.array([0.5 * (c.K[0, 0] + c.K[1, 1]) for c in cameras])
    if not (z > 0).all():
        raise InputError("cameras", "centre", "the object's centre is behind a camera")
    return float(np.median(f / z))
