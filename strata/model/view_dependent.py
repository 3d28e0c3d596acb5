"""A view-dependent dynamic texture on a captured mesh, and the flat texture it is measured against
(thesis §4.7, §6.1.2).

The photos warped into texture space (:class:`~strata.model.view_textures.ViewTextures`) are the training
images. Each has the texels its view saw (weight > 0); the others are missing and filled as
``DynamicTextureConfig.missing`` says (``mean``: the texel's mean over the views that saw it, §6.1.2; ``em``:
the low-rank imputation of :mod:`strata.model.dynamic_texture`). Each view's coefficients, as functions of
its direction in the mesh's frame, are interpolated by a cubic RBF over the sphere and baked into an
octahedral LUT. The renderer looks them up per pixel at the direction toward the viewer.

The **flat texture** is the per-texel weighted mean of the views (weights: cos θ), as a model with no basis.

After fitting, every plane is extended into the texels no view saw and the gutters between charts
(nearest seen texel), so bilinear sampling and box-filtered chroma never pull in empty texels.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from strata.core.colour import rgb_to_yuv
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.direction_lut import build_lut, fit
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import ChannelBasis, DynamicTexture, DynamicTextureConfig, fit_dynamic_texture
from strata.model.texture_warp import fill_gutters, gutter_sources
from strata.model.view_store import ViewStore
from strata.model.view_textures import ViewTextures

LUT_RESOLUTION = 32
# Views often come close together (a video: 0.4° apart on the hotel), where the interpolating RBF oscillates
# wildly just off the samples (weights of 4·10⁶). A little smoothing (λ = 0.01, see direction_lut.fit) took
# the hotel's held-out frames from 25.5 dB to 34.2 dB.
SMOOTHING = 0.01


def _seen_at(seen: np.ndarray, factor: int, shape: tuple[int, int]) -> np.ndarray:
    h, w = seen.shape
    padded = np.zeros((shape[0] * factor, shape[1] * factor), bool)
    padded[:h, :w] = seen
    return padded.reshape(shape[0], factor, shape[1], factor).any(axis=(1, 3))


def _filled(texture: DynamicTexture, seen: np.ndarray) -> DynamicTexture:
    channels = []
    for ch in texture.channels:
        source = gutter_sources(_seen_at(seen, ch.factor, ch.mean.shape))
        if source is None:
            channels.append(ch)
            continue
        # a plane at a time, in place (the fit's own arrays): a 4096² channel's planes are a gigabyte
        for plane in ch.basis:
            plane[...] = plane[source]
        channels.append(replace(ch, mean=ch.mean[source]))
    return replace(texture, channels=tuple(channels))


def lut_resolution_for(directions: np.ndarray) -> int:
    """A table fine enough for the views' spread: about 10 texels across it (a texel near the map's centre,
    +z, spans 2/R rad), between 32 and 128. A turntable all around gets 32; a video's narrow arc gets more."""
    mean = directions.mean(axis=0)
    mean /= max(np.linalg.norm(mean), 1e-12)
    spread = float(np.arccos(np.clip(directions @ mean, -1, 1)).max())
    return int(np.clip(20.0 / max(spread, 1e-6), LUT_RESOLUTION, 128))


def fit_view_dependent(views: ViewTextures | ViewStore, mesh: TriangleMesh, config: DynamicTextureConfig | None = None,
                       lut_resolution: int | None = None, smoothing: float = SMOOTHING, camera_space: bool = False,
                       memory: float | None = None) -> DynamicModel:
    """The view-dependent dynamic model of ``mesh`` (atlased, UVs matching ``views``) from its warped views (in
    memory or a :class:`~strata.model.view_store.ViewStore`: the fit reads one filled view at a time); the
    LUT resolution by default from the views' spread (:func:`lut_resolution_for`). ``camera_space`` weights
    each texel by the photo pixels it covers (the views' ``coverage``; thesis §7.1.3, see
    :mod:`strata.model.dynamic_texture`). ``memory`` bounds the fit's stacks
    (:func:`~strata.model.dynamic_texture.fit_plan`)."""
    coverage = views.filled_coverage()
    if camera_space and coverage is None:
        raise InputError("view textures", "coverage", "a camera-space fit needs the texels' coverage of the photos")
    view = functools.lru_cache(maxsize=1)(views.view)  # the fit asks for each view's texture, then its mask
    texture = fit_dynamic_texture(lambda i: view(i)[0], len(views), config, masks=lambda i: view(i)[1],
                                  texel_weights=coverage if camera_space else None, memory=memory)
    view.cache_clear()
    coefficients = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    resolution = lut_resolution or lut_resolution_for(views.directions)
    lut = build_lut(fit(views.directions, coefficients, smoothing), resolution, "sphere") \
        if coefficients.shape[1] else None
    return DynamicModel(mesh, _filled(texture, views.seen()), lut, "view")


def flat_model(views: ViewTextures, mesh: TriangleMesh) -> DynamicModel:
    """The flat-texture baseline: the weighted mean of the views on the same mesh, with no basis."""
    mean, seen = views.filled().flat()
    yuv = fill_gutters(rgb_to_yuv(mean).astype(np.float32), seen)
    empty = np.zeros((0, *mean.shape[:2]), np.float32)
    channels = tuple(ChannelBasis(np.ascontiguousarray(yuv[..., c]), empty, np.zeros((len(views), 0), np.float32),
                                  np.zeros(0, np.float32), 1) for c in range(3))
    return DynamicModel(mesh, DynamicTexture(channels, mean.shape[:2]), None, "view")
