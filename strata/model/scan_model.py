"""The scan route to a three-tier model: a high-resolution scan and photos under known lights (thesis §6.2).

Input: a scan S (a triangle mesh) and m photos I_k, each taken by a camera P_k (in the scan's frame) under one
distant light l_k (a unit direction toward the light, in the scan's frame: l = Rᵀ l_c from the photo's camera
coordinates). Output: the three tiers over one atlas.

1. **Macro: the base.** S decimated to ``faces`` triangles (:func:`strata.model.simplify.decimate`, which keeps
   the surface manifold and closed), atlased (:mod:`strata.model.atlas`).
2. **Meso: the displacement** d(u, v) along the base's interpolated normals N, baked from S
   (:func:`strata.model.displacement_bake.bake_displacement`, §5.3), with S's normals n_S at the hits: the
   displaced surface X(u, v) = P(u, v) + d(u, v) N(u, v) lies on the scan.
3. **Micro: the light-dependent texture.** Every photo is warped into the base's atlas *through the displaced
   surface*: texel (u, v) takes I_k at the projection of X(u, v) when X is visible from camera k
   (:func:`strata.model.texture_warp.warp_view`: in the image and the silhouette, n_S facing the camera, depth
   within tolerance of the *scan's* depth map, so the scan's own folds and ears occlude), weighted by
   cos θ_k = n_S·v_k. The material is close to diffuse, so a texel's radiance depends on the light, not on the
   view; for each distinct light j the views that see a texel are merged into one texture by the weighted
   mean t_j(u, v) = Σ_k w_k t_k(u, v) / Σ_k w_k over the photos k of light j. A texel no view sees (under the
   object) takes the observations of the nearest seen surface point in 3D; the gutters between charts take the
   nearest chart texel (:func:`strata.model.texture_warp.fill_gutters`). The per-light textures t_j then play
   the part of a fixed-camera capture's photos: the relightable fit
   (:func:`strata.model.relightable.fit_relightable_report`, ch. 4: mean + PCA basis per Y/U/V in linear light,
   basis counts within a byte budget and coefficient functions of the light chosen on held-out lights) fits
   them as functions of l_j.

**Frames.** A light-parameter dynamic texture on a displaced object is looked up, at render time, at the scene
light turned into the *model's* frame (``SceneObject.to_model_direction``, then
``DynamicModel.coefficient_table``; ``appearance_at_hits`` in :mod:`strata.render.frame_renderer`), so the
model's coefficient table must be indexed by model-frame directions. The relightable fit, however, bakes its
table over the hemisphere z ≥ 0 of a *surface frame* (z toward the camera of a fixed-camera capture). The two
are reconciled by a light frame: the rotation Q whose third row is the lights' mean direction ā, so that every
training light Q l_j lies in the fit's hemisphere (lights more than :data:`HORIZON` below ā's horizon are
refused: they would be clamped). The fit runs on Q l_j; its hemisphere table T_h is then re-baked over the
whole sphere of model-frame directions, T_s(d) = T_h(Q d) (least squares, :func:`strata.model.direction_lut.
build_lut`, at ⌈√2 R⌉ texels a side: the sphere map spreads R² texels over 4π where the hemisphere's cover
2π, so this keeps the angular density). Directions below ā's horizon read the horizon's values, as the fit's
own table does. The model file then holds model-frame directions, as a view-dependent model's do.

**Why the displaced surface, not the base.** Warping through the base puts each photo's colour at the wrong
place wherever the scan stands off the base (by up to the displacement scale), and the base's silhouette and
self-occlusion are not the object's. Through the displaced surface the texture registers with what the
ray caster draws: the renderer shows t at the (u, v) of the ray's hit on the same displaced surface.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.direction_lut import build_lut, lookup
from strata.model.displacement_bake import DisplacementMap, bake_displacement, displaced_surface, nonmanifold_edges
from strata.model.dynamic_model import DynamicModel
from strata.model.relightable import DEFAULT_BUDGET, RelightFitReport, fit_relightable_report
from strata.model.simplify import decimate
from strata.model.texture_warp import SurfaceMap, WarpConfig, fill_gutters, surface_map, warp_views

HORIZON = 0.1  # lights this far below the lights' mean horizon are still accepted (clamped), as the readers do
SAME_LIGHT_DEG = 0.5  # photos whose world light directions agree this closely share one light
DEFAULT_WARP = WarpConfig()
MIN_IN_VIEW = 0.5  # the fraction of the scan a camera must see (in its image), and of that, on the silhouette


@dataclass(frozen=True)
class ScanConfig:
    """``faces`` of the base, the atlas ``texture`` side (texels; the displacement and the dynamic texture share
    it), the dynamic texture's byte ``budget`` per texel, the bake's ``max_distance`` (None: its default) and
    the warp's tolerances."""

    faces: int = 4000
    texture: int = 256
    budget: float = DEFAULT_BUDGET
    max_distance: float | None = None
    warp: WarpConfig = field(default_factory=WarpConfig)


@dataclass(frozen=True, eq=False)
class LitPhotos:
    """The photos: ``photos[k]`` sRGB 8-bit H×W×3, its silhouette ``masks[k]`` (H×W bool), ``cameras[k]`` (in
    the scan's frame) and ``lights[k]`` (unit, toward the light, in the scan's frame); ``source`` names the
    capture in errors."""

    photos: Sequence[np.ndarray]
    masks: Sequence[np.ndarray]
    cameras: Sequence[Camera]
    lights: np.ndarray
    source: str = "capture"

    def __len__(self) -> int:
        return len(self.photos)

    def subset(self, keep: Sequence[int]) -> LitPhotos:
        keep = list(keep)
        return LitPhotos([self.photos[k] for k in keep], [self.masks[k] for k in keep],
                         [self.cameras[k] for k in keep], self.lights[keep], self.source)


@dataclass(frozen=True, eq=False)
class LightAppearance:
    """A fitted light-dependent texture over an atlased mesh (model-frame sphere table), the fit's report,
    the distinct lights (n, 3), the light frame Q (rows: model → light frame), the per-light textures it was
    fitted to (n, H, W, 3 linear RGB) and the fraction of surface texels some view saw."""

    model: DynamicModel
    report: RelightFitReport
    lights: np.ndarray
    light_frame: np.ndarray
    textures: np.ndarray
    seen_fraction: float


@dataclass(frozen=True, eq=False)
class ScanModel:
    """The three tiers: ``displacement`` (its base mesh is the macro tier) and ``appearance`` over that base."""

    displacement: DisplacementMap
    appearance: LightAppearance
    seconds: dict[str, float] = field(default_factory=dict)


def world_lights(cameras: Sequence[Camera], camera_lights: np.ndarray) -> np.ndarray:
    """Camera-frame light directions (m, 3), one per photo, in the world (the scan's frame): l = Rᵀ l_c."""
    return np.stack([c.R.T @ np.asarray(d, np.float64) for c, d in zip(cameras, camera_lights, strict=True)])


def group_lights(lights: np.ndarray, tolerance_deg: float = SAME_LIGHT_DEG) -> tuple[np.ndarray, np.ndarray]:
    """The distinct directions (n, 3) among the photos' world lights (m, 3), in order of first appearance, and
    each photo's index into them: photos of one light from several cameras share one light."""
    cos = math.cos(math.radians(tolerance_deg))
    distinct: list[np.ndarray] = []
    index = np.empty(len(lights), np.int64)
    for k, light in enumerate(np.asarray(lights, np.float64)):
        match = next((j for j, d in enumerate(distinct) if d @ light >= cos), None)
        if match is None:
            distinct.append(light / np.linalg.norm(light))
            match = len(distinct) - 1
        index[k] = match
    return np.array(distinct), index


def light_frame(lights: np.ndarray, source: object = "lights") -> np.ndarray:
    """The rotation Q (rows: model → light frame) whose +z is the lights' mean direction (module docstring), or
    :class:`InputError` when some light is more than :data:`HORIZON` below that direction's horizon."""
    mean = np.asarray(lights, np.float64).mean(axis=0)
    axis = mean / max(float(np.linalg.norm(mean)), 1e-12)
    low = lights @ axis
    if not np.linalg.norm(mean) > 1e-6 or low.min() < -HORIZON:
        worst = int(np.argmin(low))
        raise InputError(source, f"light {worst}", f"{-low[worst]:.2f} below the horizon of the lights' mean "
                         "direction: the lights span more than a hemisphere, which one light-dependent texture "
                         "table over a hemisphere cannot hold")
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(axis, x), axis])


def check_in_view(scan: TriangleMesh, photos: LitPhotos, scan_source: object = "scan") -> None:
    """:class:`InputError` naming the first camera that does not see the scan: less than :data:`MIN_IN_VIEW` of
    its vertices in front of it and on its image ("object outside the cameras"), or, of those, less than that
    on the photo's silhouette (the cameras are not in the scan's frame)."""
    step = max(len(scan.positions) // 5000, 1)
    points = scan.positions[::step].astype(np.float64)
    for camera, mask in zip(photos.cameras, photos.masks, strict=True):
        inside = camera.in_frustum(points)
        name = camera.name or "camera"
        if inside.mean() < MIN_IN_VIEW:
            raise InputError(photos.source, f"{name}.R/t", f"object outside the cameras: {100 * inside.mean():.0f} % "
                             f"of {scan_source} is in this camera's view (the cameras must be in the scan's frame)")
        uv, _ = camera.project(points[inside])
        near = ndimage.binary_dilation(mask, iterations=2)
        on = near[np.rint(uv[:, 1]).astype(np.int64).clip(0, camera.height - 1),
                  np.rint(uv[:, 0]).astype(np.int64).clip(0, camera.width - 1)]
        if on.mean() < MIN_IN_VIEW:
            raise InputError(photos.source, f"{name}.R/t", f"object outside the cameras: only {100 * on.mean():.0f} % "
                             f"of {scan_source} projects onto this photo's silhouette (the cameras must be in the "
                             "scan's frame)")


def texels_per_unit_of_atlas(mesh: TriangleMesh, surface: SurfaceMap) -> float:
    """Texels per unit length of an atlased mesh: √(surface texels / surface area)."""
    p = mesh.positions.astype(np.float64)
    a, b, c = (p[mesh.faces[:, i]] for i in range(3))
    area = 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
    return math.sqrt(len(surface.texel) / max(area, 1e-30))


def light_textures(mesh: TriangleMesh, occluder: TriangleMesh, photos: LitPhotos, size: tuple[int, int],
                   surface: SurfaceMap | None = None, config: WarpConfig = DEFAULT_WARP,
                   progress: Callable[[int], object] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Per distinct light: the weighted mean (n, H, W, 3, linear RGB) over its photos of their warps into
    ``mesh``'s atlas (through ``surface``, default ``mesh``'s own; ``occluder`` decides visibility), never-seen
    texels lent from the nearest seen surface point, gutters filled; the lights (n, 3), each photo's light
    index, and the fraction of surface texels seen."""
    surface = surface_map(mesh, size) if surface is None else surface
    lights, index = group_lights(photos.lights)
    tpu = texels_per_unit_of_atlas(mesh, surface)
    out = np.empty((len(lights), *size, 3), np.float32)
    seen_any = np.zeros(size, bool)
    for j in range(len(lights)):
        members = np.flatnonzero(index == j)
        warped = warp_views(lambda i, members=members: photos.photos[members[i]],
                            [photos.masks[k] for k in members], [photos.cameras[k] for k in members], occluder,
                            size, tpu, config, progress, surface=surface)
        seen_any |= warped.weights.sum(axis=0) > 0
        mean, _ = warped.filled().flat()
        out[j] = fill_gutters(mean, surface.valid)
    return out, lights, index, float(seen_any[surface.valid].mean())


def fit_light_appearance(mesh: TriangleMesh, occluder: TriangleMesh, photos: LitPhotos, size: tuple[int, int],
                         surface: SurfaceMap | None = None, budget: float = DEFAULT_BUDGET,
                         config: WarpConfig = DEFAULT_WARP, progress: Callable[[int], object] | None = None
                         ) -> LightAppearance:
    """The light-dependent dynamic texture over ``mesh``'s atlas from ``photos`` (see the module): per-light
    textures (:func:`light_textures`), the relightable fit in the light frame, its table re-baked over the
    sphere of model-frame directions."""
    if mesh.uvs is None:
        raise InputError("mesh", "uvs", "the mesh needs an atlas (texture coordinates) for a dynamic texture")
    textures, lights, _, seen = light_textures(mesh, occluder, photos, size, surface, config, progress)
    if len(lights) < 3:
        raise InputError(photos.source, "lights", f"{len(lights)} distinct light directions: a light-dependent "
                         "texture needs at least 3")
    q = light_frame(lights, photos.source)
    fitted, report = fit_relightable_report(textures, lights @ q.T, basis="auto", budget=budget)
    lut = None
    if fitted.lut is not None:
        resolution = math.ceil(math.sqrt(2.0) * fitted.lut.resolution)
        lut = build_lut(lambda d: lookup(fitted.lut, d @ q.T), resolution, "sphere", "least-squares")
    record = {**report.record(), "lightFrame": {"rows": q.tolist(), "table": "the fit's hemisphere table over "
                                                 "the light frame, re-baked over model-frame directions"}}
    model = DynamicModel(mesh, fitted.texture, lut, "light", record)
    return LightAppearance(model, report, lights, q, textures, seen)


def build_scan_model(scan: TriangleMesh, photos: LitPhotos, config: ScanConfig = ScanConfig(),
                     progress: Callable[[str], object] | None = None,
                     photo_progress: Callable[[int], object] | None = None,
                     scan_source: object = "scan") -> ScanModel:
    """The three tiers from a scan and lit photos (see the module): decimate, bake, warp, fit."""
    scan = scan.validated(scan_source)
    if len(photos.lights) != len(photos):
        raise InputError(photos.source, "lights", f"{len(photos.lights)} lights for {len(photos)} photos")
    if not np.isfinite(photos.lights).all():
        raise InputError(photos.source, "lights", "a light direction is not finite")
    if not 4 <= config.faces < len(scan.faces):
        raise InputError("--faces", "faces", f"expected 4 … {len(scan.faces) - 1} (the scan has {len(scan.faces)}), "
                         f"got {config.faces}")
    bad = nonmanifold_edges(scan.faces)
    if bad:
        raise InputError(scan_source, "faces", f"the scan is not manifold ({bad} edges are shared by more than two "
                         "triangles), so no decimation of it is a base for displacement")
    check_in_view(scan, photos, scan_source)
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    v, f = decimate(scan.positions, scan.faces, config.faces)
    seconds["decimate"] = time.perf_counter() - started
    if progress:
        progress(f"decimated {len(scan.faces)} → {len(f)} faces in {seconds['decimate']:.2f} s")
    started = time.perf_counter()
    base_source = f"{scan_source} decimated to {config.faces} faces"
    dmap = bake_displacement(scan, TriangleMesh(v, f), config.texture, config.max_distance, progress, scan_source,
                             base_source)
    seconds["bake"] = time.perf_counter() - started
    started = time.perf_counter()
    appearance = fit_light_appearance(dmap.base, scan, photos, dmap.size, displaced_surface(dmap), config.budget,
                                      config.warp, photo_progress)
    seconds["appearance"] = time.perf_counter() - started
    return ScanModel(dmap, appearance, seconds)
