"""Held-out-view evaluation of captured models: the view-dependent dynamic texture against the flat texture and
view-dependent texture mapping (thesis §6.1.2, Fig. 6.7).

For every fold, the model is built from the training views only (hull, atlas, warping, fits) and each
held-out view is rendered from its own camera. The render is compared with the photo inside the photo's
silhouette: PSNR and SSIM of the 8-bit sRGB images. A dynamic texture is drawn by the CPU reference
renderer with per-pixel view directions. The flat texture (the weighted mean of the warped views) uses the
same mesh and atlas. VDTM blends the three training views nearest each pixel's viewing direction
(:mod:`strata.render.vdtm`).

**Bytes** count what each method keeps beyond the mesh, which all share. For DT and flat that is the stored
8-bit planes with their scales and the float16 LUT. For VDTM it is every training view's texture at 8 bits
with an 8-bit weight.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from strata.core.camera import Camera
from strata.core.colour import linear_to_srgb8
from strata.eval.relight import masked_ssim, psnr
from strata.model.capture_model import CaptureConfig, basis_for, fitting_of
from strata.model.displacement_bake import DisplacementMap
from strata.model.dynamic_model import DynamicModel
from strata.model.view_dependent import fit_view_dependent, flat_model
from strata.model.view_textures import ViewTextures
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import Granularity, Scene, SceneObject
from strata.render.software import render
from strata.render.vdtm import render_vdtm, vdtm_nbytes

# A size to score: basis images (Y, U, V), or (Y, U, V, F) with F the chroma planes' box factor; or AUTO, what
# `strata capture` chooses for the training views (:func:`~strata.model.capture_model.fitting_of`: its basis, and
# the chroma's basis images only where the chroma varies with the view).
Size = tuple[int, ...] | str
AUTO = "auto"
DEFAULT_BASES: tuple[Size, ...] = ((4, 2, 2), (8, 4, 4), AUTO)


@dataclass(frozen=True, eq=False)
class Method:
    """A way to draw held-out views from the warped training views: ``draw(camera) → linear RGB``, its bytes."""

    name: str
    draw: Callable[[Camera], np.ndarray]
    nbytes: int


def methods_for(views: ViewTextures, mesh, bases: Sequence[Size] = DEFAULT_BASES,
                missing: str = "mean", model: DynamicModel | None = None, granularity: Granularity = "object",
                camera_space: bool = False, displacement: DisplacementMap | None = None,
                chroma_factor: int | None = None) -> list[Method]:
    """DT at each basis size (or the given ``model``), flat texture and VDTM, all on ``mesh`` (atlased); the DT
    drawn at ``granularity``; a size's chroma planes at its own factor F, else ``chroma_factor`` or as
    ``strata capture`` chooses for the atlas (named "DT Y/U/V chroma/F" where F is not 1; :data:`AUTO` as
    "DT auto Y/U/V", the counts it came to); with ``camera_space``, each size also fitted in camera space
    ("DT … camera"); with ``displacement`` (over ``mesh``), DT and flat are drawn as three-tier models, looked
    up where each pixel's ray hits the displaced surface (the CPU ``software-tetra`` caster; VDTM stays on
    ``mesh``)."""
    caster = FrameRenderer("software-tetra") if displacement is not None else None

    def dynamic(m: DynamicModel) -> Callable[[Camera], np.ndarray]:
        if caster is not None:
            displaced = Scene((SceneObject.displaced(displacement, appearance=m),))
            return lambda camera: caster.render(displaced, camera).colour
        scene = Scene((SceneObject.dynamic(m),))
        return lambda camera: render(scene, camera, granularity).colour

    methods = []
    spaces = (False, True) if camera_space else (False,)
    def fitted(size: Size, space: bool) -> tuple[str, str, DynamicModel]:
        auto = size == AUTO  # else the counts, and their chroma factor where given
        asked = CaptureConfig(basis=None if auto else size[:3], missing=missing,
                              chroma_factor=size[3] if not auto and len(size) > 3 else chroma_factor)
        config = fitting_of(asked, len(views), views.size)  # as strata capture fits them
        f = config.factor[1]
        suffix = ("" if f == 1 else f" chroma/{f}") + (" camera" if space else "")
        return ("auto " if auto else ""), suffix, fit_view_dependent(views, mesh, config, camera_space=space).stored()

    models = [("", "", model)] if model is not None else [
        fitted(b, space) for b in fitting_bases(bases, len(views)) for space in spaces]
    for prefix, suffix, m in models:
        methods.append(Method(f"DT {prefix}" + "/".join(map(str, m.basis_counts)) + suffix, dynamic(m), m.nbytes()))
    flat = flat_model(views, mesh).stored()
    methods.append(Method("flat", dynamic(flat), flat.nbytes()))
    filled = views.filled()
    methods.append(Method("VDTM", lambda camera: render_vdtm(mesh, filled, camera).colour, vdtm_nbytes(views)))
    return methods


def fitting_bases(bases: Sequence[Size], views: int) -> list[Size]:
    """The sizes to fit from ``views`` training views: each of ``bases`` that fits, and one too large for
    the views shrunk as ``strata capture`` shrinks its default (:func:`~strata.model.capture_model.basis_for`;
    a chroma factor kept); :data:`AUTO` as it is; duplicates once."""
    out = []
    for b in bases:
        if b != AUTO:
            counts = tuple(b[:3])
            b = tuple(b) if max(counts) < views else basis_for(views, counts) + tuple(b[3:])
        if b not in out:
            out.append(b)
    return out


Scores = dict[str, dict[str, list]]


def score_views(methods: Sequence[Method], cameras: Sequence[Camera], photos: Sequence[np.ndarray],
                masks: Sequence[np.ndarray], keep: int = 0) -> tuple[Scores, list[list[np.ndarray]]]:
    """Per method, PSNR and SSIM lists over the held-out views; and, for the first ``keep`` views, the tiles
    photo | each method's render."""
    scores = {m.name: {"psnr": [], "ssim": [], "bytes": [m.nbytes]} for m in methods}
    tiles = []
    for j, (camera, photo, mask) in enumerate(zip(cameras, photos, masks, strict=True)):
        row = [np.where(mask[..., None], photo[..., :3], 0).astype(np.uint8)]
        for m in methods:
            image = linear_to_srgb8(m.draw(camera))
            scores[m.name]["psnr"].append(psnr(image, photo[..., :3], mask))
            scores[m.name]["ssim"].append(masked_ssim(image, photo[..., :3], mask))
            row.append(image)
        if j < keep:
            tiles.append(row)
    return scores, tiles


def merge(total: Scores, fold: Scores) -> Scores:
    """Scores of several folds together (bytes: one entry per fold)."""
    for name, s in fold.items():
        entry = total.setdefault(name, {"psnr": [], "ssim": [], "bytes": []})
        for key in ("psnr", "ssim", "bytes"):
            entry[key] += s[key]
    return total


def summarize(scores: Scores) -> list[dict]:
    """Per method: mean PSNR and SSIM over the held-out views, mean bytes over the folds."""
    return [{"method": name, "psnr": float(np.mean(s["psnr"])), "ssim": float(np.mean(s["ssim"])),
             "bytes": int(np.mean(s["bytes"])), "views": len(s["psnr"])} for name, s in scores.items()]
