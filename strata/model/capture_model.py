"""The whole capture system: photos with silhouettes and cameras → a view-dependent model (thesis §6.1.2,
Fig. 6.4–6.7).

Stages: visual hull by marching intersections (:mod:`strata.capture.hull`); decimation to about ``faces``
triangles (:mod:`strata.model.simplify`); optionally (``mvs``) the hull carved by multi-view stereo
(:mod:`strata.model.plane_sweep`, :mod:`strata.model.depth_fusion`) and decimated again; the decimated surface
offset along its normals to fit the silhouettes (:mod:`strata.model.silhouette_offset`); a texture atlas sized
from the photos' footprint
(:mod:`strata.model.atlas`); occlusion-aware warping of every photo into it
(:mod:`strata.model.texture_warp`); equalized exposure and white balance (:mod:`strata.model.exposure`); the
view-dependent dynamic texture over the views' directions
(:mod:`strata.model.view_dependent`). Each stage's time and peak memory go to a :class:`~strata.core.profile.
StageLog`. The warped views are returned too, since the flat-texture and VDTM baselines are made from them.

The model's mesh carries smooth vertex normals (welded across the atlas's seams), and the result says which
way is up in the capture (:mod:`strata.model.orientation`), so the model file can stand it up in glTF's +Y-up
world.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from strata.capture.hull import HullConfig, visual_hull
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.model.atlas import Atlas, build_atlas
from strata.model.depth_fusion import MVSConfig, refine_by_stereo
from strata.model.displacement_bake import DisplacementMap, bake_displacement, displaced_surface
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.exposure import Exposure, corrected, estimate_exposure
from strata.model.orientation import Orientation, capture_orientation, welded_vertex_normals
from strata.model.photo_consistency import RefineConfig, refine_by_photo_consistency
from strata.model.silhouette_offset import offset_to_silhouettes
from strata.model.simplify import decimate
from strata.model.texture_memory import texture_plan
from strata.model.texture_warp import WarpConfig, texels_per_unit_of, warp_views
from strata.model.view_dependent import fit_view_dependent
from strata.model.view_store import ViewStore, store_views
from strata.model.view_textures import ViewTextures

# The basis of a capture with many views; fewer views get fewer (:func:`basis_for`). Chroma at the luma's
# resolution and half its count: on lego's held-out views 16/8/8 at full resolution scores 21.97 dB against
# 21.47 for the thesis's 16/4/4 at half (docs/architecture.md, "Chroma at the luma's resolution").
LARGEST_BASIS = (16, 8, 8)
# Chroma at the luma's resolution up to atlases this wide; beyond, at half (4:2:0, as images and video keep it):
# a 4096² atlas's 16/8/8 at full resolution would hold 2.1 GB of float32 basis planes.
FULL_CHROMA_SIDE = 2048


def chroma_factor_for(requested: int | None, size: tuple[int, int]) -> int:
    """The U and V planes' box factor for an H×W atlas: ``requested``, or by default 1 up to
    :data:`FULL_CHROMA_SIDE` texels a side and 2 beyond."""
    if requested is not None:
        return requested
    return 1 if max(size) <= FULL_CHROMA_SIDE else 2


# The automatic basis gives a chroma channel basis images only where its variation across the photos is at least
# this fraction of the luma's (both per texel; :class:`~strata.model.dynamic_texture.DynamicTextureConfig`): the
# grey Middlebury dinos' chroma varies 0.4–2 % as much, lego's and the demo turntable's 4.2–12 %.
CHROMA_FLOOR = 0.03


def basis_for(views: int, largest: tuple[int, int, int] = LARGEST_BASIS) -> tuple[int, int, int]:
    """The default basis for ``views`` photos: Y = min(16, views − 1) (m photos minus their mean span at most
    m − 1 directions, so a larger basis only pads with empty images), U = V = min(8, ⌈Y/2⌉), the 2 : 1 luma to
    chroma split of the sizes 4/2/2, 8/4/4 and 16/8/8."""
    y = max(0, min(largest[0], views - 1))
    chroma = -(-y // 2)
    return y, min(largest[1], chroma), min(largest[2], chroma)


@dataclass(frozen=True)
class CaptureConfig:
    """Hull resolution (rays per axis), target faces, largest texture side, basis per channel (None: by the
    number of views, :func:`basis_for`), missing-texel fill, warping tolerances; ``mvs``: carve the hull by
    multi-view stereo (None: the hull as it is, the default); ``camera_space``: fit the dynamic texture to the
    photos' pixels rather than the texels (thesis §7.1.3); ``meso``: bake the full-resolution surface onto the
    decimated base as a displacement map and warp the photos through it (thesis §6.2's three tiers);
    ``memory``: the bytes the texture stages may hold, the views streamed through scratch files
    (:mod:`strata.model.view_store`; None: every view in memory, which the result then keeps for baselines);
    ``offset``: grid spacings the decimated surface is moved along its normals to fit the silhouettes
    (:mod:`strata.model.silhouette_offset`; None: chosen by them, 0: not moved), ``mask_margin`` the pixels by
    which the masks are known to be wider than the object (they are eroded by it for that choice);
    ``chroma_factor`` the box factor of the dynamic texture's U and V planes (1: the luma's resolution, 2: half,
    as relighting keeps them; None: by the atlas's size, :func:`chroma_factor_for`)."""

    resolution: int = 256
    faces: int = 20000
    texture: int = 1024
    basis: tuple[int, int, int] | None = None
    missing: str = "mean"
    warp: WarpConfig = field(default_factory=WarpConfig)
    exposure: bool = True
    refine: RefineConfig | None = None
    mvs: MVSConfig | None = None
    camera_space: bool = False
    memory: float | None = None
    meso: bool = False
    offset: float | None = None
    mask_margin: int = 0
    chroma_factor: int | None = None


@dataclass(frozen=True, eq=False)
class CaptureResult:
    model: DynamicModel
    views: ViewTextures | None  # None where they were streamed
    atlas: Atlas
    log: StageLog
    orientation: Orientation
    exposure: Exposure | None = None
    displacement: DisplacementMap | None = None  # the meso tier, over the model's mesh (``config.meso``)
    hull: TriangleMesh | None = None  # the decimated hull before stereo carved it (``config.mvs``)


def capture_surfaces(cameras: Sequence[Camera], masks: Sequence[np.ndarray], config: CaptureConfig, log: StageLog,
                     progress: Callable[[str, int, int], object] | None = None, source: str = "capture",
                     photos: Callable[[int], np.ndarray] | None = None) -> tuple[TriangleMesh, TriangleMesh]:
    """Hull and decimate: the macro-scale mesh of the silhouettes (:func:`decimated_hull`); with ``config.mvs``,
    carved where the sRGB ``photos(i)`` show empty space inside it, then offset to fit the silhouettes
    (:func:`refined_surfaces`). Returns the decimated mesh and the full-resolution surface it was decimated from
    (the meso tier's source)."""
    return refined_surfaces(*decimated_hull(cameras, masks, config, log, progress, source), cameras, masks, config,
                            log, progress, photos, source)


def decimated_hull(cameras: Sequence[Camera], masks: Sequence[np.ndarray], config: CaptureConfig, log: StageLog,
                   progress: Callable[[str, int, int], object] | None = None, source: str = "capture"
                   ) -> tuple[TriangleMesh, TriangleMesh]:
    """The visual hull decimated to ``config.faces`` (stages ``hull``, ``simplify``), and its full-resolution
    surface."""
    with log.stage("hull") as entry:
        hull = visual_hull(cameras, masks, HullConfig(resolution=config.resolution),
                           None if progress is None else lambda n=1: progress("hull", n, len(cameras)), source=source)
        entry["faces"] = len(hull.mesh.faces)
    with log.stage("simplify") as entry:
        vertices, faces = decimate(hull.mesh.positions, hull.mesh.faces, min(config.faces, len(hull.mesh.faces)))
        entry["faces"] = len(faces)
    return TriangleMesh(vertices, faces), hull.mesh


def refined_surfaces(mesh: TriangleMesh, full: TriangleMesh, cameras: Sequence[Camera], masks: Sequence[np.ndarray],
                     config: CaptureConfig, log: StageLog, progress: Callable[[str, int, int], object] | None = None,
                     photos: Callable[[int], np.ndarray] | None = None, source: str = "capture"
                     ) -> tuple[TriangleMesh, TriangleMesh]:
    """The decimated hull ``mesh`` (of the surface ``full``) carved by multi-view stereo with ``config.mvs``
    (stages ``sweep``, ``fuse``, ``mvs simplify``), then offset to fit the silhouettes (stage ``offset``): the
    decimated mesh and the full-resolution surface it was decimated from."""
    if config.mvs is not None and photos is None:
        raise InputError(source, "photos", "multi-view stereo (mvs) needs the photos")
    lo, hi = mesh.bounds()  # the fusion lays its grid over this box; the hull's rays spanned about the same
    grid = config.resolution if config.mvs is None else config.mvs.fusion.resolution
    if config.mvs is not None:
        hull_log = StageLog()
        mesh, full = refine_by_stereo(mesh, photos, masks, cameras, config.faces, config.mvs, hull_log, progress)
        log.stages.update({("mvs " + k if k == "simplify" else k): e for k, e in hull_log.stages.items()})
    with log.stage("offset") as entry:
        fit = offset_to_silhouettes(mesh, cameras, masks, float((hi - lo).max()) / (grid - 1), config.offset,
                                    config.mask_margin)
        entry["offset"] = fit.offset
        entry["mismatch"] = [round(fit.before, 4), round(fit.after, 4)]
    return fit.mesh.validated(source), full


def capture_mesh(cameras: Sequence[Camera], masks: Sequence[np.ndarray], config: CaptureConfig, log: StageLog,
                 progress: Callable[[str, int, int], object] | None = None, source: str = "capture",
                 photos: Callable[[int], np.ndarray] | None = None) -> TriangleMesh:
    """The decimated mesh of :func:`capture_surfaces`."""
    return capture_surfaces(cameras, masks, config, log, progress, source, photos)[0]


def refine_mesh(mesh: TriangleMesh, photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray],
                cameras: Sequence[Camera], config: CaptureConfig, log: StageLog) -> TriangleMesh:
    """The mesh moved inward to where the photos agree (:mod:`strata.model.photo_consistency`), when
    ``config.refine`` asks for it; else the mesh as it is."""
    if config.refine is None:
        return mesh
    with log.stage("refine") as entry:
        refined = refine_by_photo_consistency(mesh, photos, cameras, config.refine, masks)
        entry["scored"] = round(refined.scored, 3)
        entry["mean_offset"] = float(refined.offset.mean())
    return refined.mesh


def fitting_of(config: CaptureConfig, views: int, size: tuple[int, int]) -> DynamicTextureConfig:
    """The dynamic texture's fit for ``views`` photos into an H×W atlas: the basis asked for, or :func:`basis_for`
    them with the chroma's basis images only where the chroma varies with the view (:data:`CHROMA_FLOOR`);
    chroma at :func:`chroma_factor_for` the atlas."""
    f = chroma_factor_for(config.chroma_factor, size)
    automatic = config.basis is None
    return DynamicTextureConfig(basis=basis_for(views) if automatic else config.basis, factor=(1, f, f),
                                missing=config.missing, chroma_floor=CHROMA_FLOOR if automatic else 0.0)


def texture_views(mesh: TriangleMesh, photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray],
                  cameras: Sequence[Camera], config: CaptureConfig, log: StageLog,
                  progress: Callable[[str, int, int], object] | None = None, stream: bool = False,
                  high: TriangleMesh | None = None
                  ) -> tuple[Atlas, ViewTextures | ViewStore, Exposure | None, DisplacementMap | None]:
    """Atlas the mesh at the photos' footprint, warp every photo into it and (``config.exposure``) divide each
    by its exposure and white-balance gains (:mod:`strata.model.exposure`); all views in memory, or with
    ``stream`` one at a time into a :class:`~strata.model.view_store.ViewStore` within ``config.memory``.

    With ``high`` (the surface ``mesh`` was decimated from), the meso tier: ``high`` is baked onto the atlased
    mesh as a displacement map over the texture's own texels (stage ``bake``), and the photos are warped through
    the displaced surface, ``high`` deciding what each camera sees, so the texture registers with what a ray
    caster draws (as the scan route does, :mod:`strata.model.scan_model`)."""
    lo, hi = mesh.bounds()
    with log.stage("atlas") as entry:
        atlas = build_atlas(mesh, config.texture, texels_per_unit_of(cameras, (lo + hi) / 2))
        entry["charts"] = atlas.charts
    dmap, surface, occluder = None, None, atlas.mesh
    if high is not None:
        with log.stage("bake") as entry:
            dmap = bake_displacement(high, atlas.mesh, atlas.size, high_source="the full-resolution surface",
                                     base_source="the decimated mesh")
            surface, occluder = displaced_surface(dmap), high
            entry["scale"] = round(dmap.scale, 6)
            entry["hit"] = round(dmap.hit_fraction, 4)
        atlas = replace(atlas, mesh=dmap.base)
    with log.stage("warp") as entry:
        bar = None if progress is None else lambda n: progress("warp", n, len(cameras))
        if stream:
            # refuse before warping
            texture_plan(config.memory, cameras, atlas.size, fitting_of(config, len(cameras), atlas.size))
            views = store_views(photos, masks, cameras, occluder, atlas.size, atlas.texels_per_unit, config.warp,
                                bar, surface=surface)
            entry["bytes"] = views.nbytes
        else:
            views = warp_views(photos, masks, cameras, occluder, atlas.size, atlas.texels_per_unit, config.warp, bar,
                               surface=surface)
            entry["bytes"] = views.textures.nbytes + views.weights.nbytes
    exposure = None
    if config.exposure:
        with log.stage("exposure") as entry:
            exposure = estimate_exposure(views)
            views = corrected(views, exposure)
            entry["pairs"] = exposure.pairs
    return atlas, views, exposure, dmap


def build_capture_model(photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray], cameras: Sequence[Camera],
                        config: CaptureConfig = CaptureConfig(),
                        progress: Callable[[str, int, int], object] | None = None,
                        source: str = "capture") -> CaptureResult:
    """Every stage, from sRGB photos (``photos(i)``), silhouettes and cameras to the stored model; with
    ``config.memory`` the views are streamed (and the result keeps none); with ``config.meso`` three tiers."""
    log = StageLog()
    hull, hull_full = decimated_hull(cameras, masks, config, log, progress, source)
    mesh, full = refined_surfaces(hull, hull_full, cameras, masks, config, log, progress, photos, source)
    del hull_full
    mesh = refine_mesh(mesh, photos, masks, cameras, config, log)
    stream = config.memory is not None
    atlas, views, exposure, dmap = texture_views(mesh, photos, masks, cameras, config, log, progress, stream,
                                                 full if config.meso else None)
    del full
    with log.stage("texture") as entry:
        smooth = replace(atlas.mesh, normals=welded_vertex_normals(atlas.mesh.positions, atlas.mesh.faces))
        fitting = fitting_of(config, len(cameras), atlas.size)
        plan = texture_plan(config.memory, cameras, atlas.size, fitting) if stream else None
        try:
            model = fit_view_dependent(views, smooth, fitting, camera_space=config.camera_space,
                                       memory=None if plan is None else plan.stack_memory).stored(in_place=True)
        finally:
            if stream:
                views.close()
        entry["bytes"] = model.nbytes()
        if plan is not None:
            entry["split"] = plan.summary()
    lo, hi = mesh.bounds()
    return CaptureResult(model, None if stream else views, atlas, log, capture_orientation(cameras, (lo + hi) / 2),
                         exposure, dmap, hull if config.mvs is not None else None)
