"""The whole capture system: photos with silhouettes and cameras → a view-dependent model (thesis §6.1.2,
Fig. 6.4–6.7).

Stages: visual hull by marching intersections (:mod:`strata.capture.hull`); decimation to about ``faces``
triangles (:mod:`strata.model.simplify`); optionally (``mvs``) the hull carved by multi-view stereo
(:mod:`strata.model.plane_sweep`, :mod:`strata.model.depth_fusion`) and decimated again; a texture atlas sized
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
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.exposure import Exposure, corrected, estimate_exposure
from strata.model.orientation import Orientation, capture_orientation, welded_vertex_normals
from strata.model.photo_consistency import RefineConfig, refine_by_photo_consistency
from strata.model.simplify import decimate
from strata.model.texture_warp import WarpConfig, texels_per_unit_of, warp_views
from strata.model.view_dependent import fit_view_dependent
from strata.model.view_textures import ViewTextures

# The basis of a capture with many views; fewer views get fewer (:func:`basis_for`).
LARGEST_BASIS = (16, 4, 4)


def basis_for(views: int, largest: tuple[int, int, int] = LARGEST_BASIS) -> tuple[int, int, int]:
    """The default basis for ``views`` photos: Y = min(16, views − 1) (m photos minus their mean span at most
    m − 1 directions, so a larger basis only pads with empty images), U = V = min(4, ⌈Y/4⌉), the 4 : 1 luma to
    chroma split of the default sizes 4/1/1, 8/2/2 and 16/4/4."""
    y = max(0, min(largest[0], views - 1))
    chroma = -(-y // 4)
    return y, min(largest[1], chroma), min(largest[2], chroma)


@dataclass(frozen=True)
class CaptureConfig:
    """Hull resolution (rays per axis), target faces, largest texture side, basis per channel (None: by the
    number of views, :func:`basis_for`), missing-texel fill, warping tolerances; ``mvs``: carve the hull by
    multi-view stereo (None: the hull as it is, the default); ``camera_space``: fit the dynamic texture to the
    photos' pixels rather than the texels (thesis §7.1.3)."""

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


@dataclass(frozen=True, eq=False)
class CaptureResult:
    model: DynamicModel
    views: ViewTextures
    atlas: Atlas
    log: StageLog
    orientation: Orientation
    exposure: Exposure | None = None


def capture_mesh(cameras: Sequence[Camera], masks: Sequence[np.ndarray], config: CaptureConfig, log: StageLog,
                 progress: Callable[[str, int, int], object] | None = None, source: str = "capture",
                 photos: Callable[[int], np.ndarray] | None = None) -> TriangleMesh:
    """Hull and decimate: the macro-scale mesh of the silhouettes; with ``config.mvs``, carved where the sRGB
    ``photos(i)`` show empty space inside it (stages ``sweep``, ``fuse``, ``simplify``)."""
    if config.mvs is not None and photos is None:
        raise InputError(source, "photos", "multi-view stereo (mvs) needs the photos")
    with log.stage("hull") as entry:
        hull = visual_hull(cameras, masks, HullConfig(resolution=config.resolution),
                           None if progress is None else lambda n=1: progress("hull", n, len(cameras)), source=source)
        entry["faces"] = len(hull.mesh.faces)
    with log.stage("simplify") as entry:
        vertices, faces = decimate(hull.mesh.positions, hull.mesh.faces, min(config.faces, len(hull.mesh.faces)))
        entry["faces"] = len(faces)
    mesh = TriangleMesh(vertices, faces)
    if config.mvs is not None:
        hull_log = StageLog()
        mesh = refine_by_stereo(mesh, photos, masks, cameras, config.faces, config.mvs, hull_log, progress)
        log.stages.update({("mvs " + k if k == "simplify" else k): e for k, e in hull_log.stages.items()})
    return mesh.validated(source)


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


def texture_views(mesh: TriangleMesh, photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray],
                  cameras: Sequence[Camera], config: CaptureConfig, log: StageLog,
                  progress: Callable[[str, int, int], object] | None = None
                  ) -> tuple[Atlas, ViewTextures, Exposure | None]:
    """Atlas the mesh at the photos' footprint, warp every photo into it and (``config.exposure``) divide each
    by its exposure and white-balance gains (:mod:`strata.model.exposure`)."""
    lo, hi = mesh.bounds()
    with log.stage("atlas") as entry:
        atlas = build_atlas(mesh, config.texture, texels_per_unit_of(cameras, (lo + hi) / 2))
        entry["charts"] = atlas.charts
    with log.stage("warp") as entry:
        views = warp_views(photos, masks, cameras, atlas.mesh, atlas.size, atlas.texels_per_unit, config.warp,
                           None if progress is None else lambda n: progress("warp", n, len(cameras)))
        entry["bytes"] = views.textures.nbytes + views.weights.nbytes
    exposure = None
    if config.exposure:
        with log.stage("exposure") as entry:
            exposure = estimate_exposure(views)
            views = corrected(views, exposure)
            entry["pairs"] = exposure.pairs
    return atlas, views, exposure


def build_capture_model(photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray], cameras: Sequence[Camera],
                        config: CaptureConfig = CaptureConfig(),
                        progress: Callable[[str, int, int], object] | None = None,
                        source: str = "capture") -> CaptureResult:
    """Every stage, from sRGB photos (``photos(i)``), silhouettes and cameras to the stored model."""
    log = StageLog()
    mesh = refine_mesh(capture_mesh(cameras, masks, config, log, progress, source, photos), photos, masks, cameras,
                       config, log)
    atlas, views, exposure = texture_views(mesh, photos, masks, cameras, config, log, progress)
    with log.stage("texture") as entry:
        basis = config.basis if config.basis is not None else basis_for(len(cameras))
        smooth = replace(atlas.mesh, normals=welded_vertex_normals(atlas.mesh.positions, atlas.mesh.faces))
        model = fit_view_dependent(views, smooth, DynamicTextureConfig(basis=basis, missing=config.missing),
                                   camera_space=config.camera_space).stored()
        entry["bytes"] = model.nbytes()
    lo, hi = mesh.bounds()
    return CaptureResult(model, views, atlas, log, capture_orientation(cameras, (lo + hi) / 2), exposure)
