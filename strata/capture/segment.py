"""Silhouettes by statistical colour segmentation (thesis §3.2.1), with a threshold recipe and alpha masks.

Background model
----------------
The user marks one or more rectangles of plain background, possibly in different images. Their N colours
``c_k`` (one row each, channels as stored) give the mean ``c̄`` and the covariance of the centred colours

    Σ = Cᵀ C / (N − 1),    C = [c_k − c̄]_k,    Σ = E λ Eᵀ   (eigen-decomposition, E orthonormal).

The thesis builds ``Cᵀ C`` without the 1/(N − 1); that factor only rescales τ by the sample count, so we
keep it to make τ independent of how large the rectangles are.

Classification (eq. 3.5)
------------------------
The thesis calls a pixel background when ``‖E_Cᵀ λ_C⁻¹ (c − c̄)‖ < τ``. We whiten with the inverse square
root instead:

    d(c) = ‖λ^{-1/2} Eᵀ (c − c̄)‖ < τ   ⇔   background,

which is the Mahalanobis distance of ``c`` from the background distribution, measured in standard
deviations. With λ⁻¹ the distance carries units of 1/colour: scaling every colour by s (a brighter
exposure, a different bit depth) divides it by s, so a τ tuned on one background means something else on
the next. With λ^{-1/2}, d is unchanged under any invertible affine change of colours applied to the
image and the rectangles alike (c ↦ A c + b), so τ reads the same on every background: for Gaussian noise
in 3 channels, d follows a χ distribution with 3 degrees of freedom whatever the background's colour or
contrast.

Noise floor: a black or saturated background can have (near) zero variance along some or all axes (the
black corner of Middlebury dino view 3 has σ < 0.05 levels), and dividing by such λ would call
every pixel that differs by one code value foreground. Each eigenvalue is therefore raised to at least
``noise_floor`` (default 2 grey levels², i.e. σ ≥ 1.4 levels: somewhat more than the 1/12 level² of 8-bit
quantisation, about what a clean camera gives in its darkest tones). Eigenvalues above the floor are left
untouched, so the invariance above holds exactly whenever every λ exceeds the floor.

Colours are taken as stored (sRGB code values 0..255), not in linear light: the classification compares a
pixel to sensor noise, and that noise, the floor and the user's τ are all naturally counted in code values;
in linear light a dark background's spread collapses toward zero and the floor would have to follow the
exposure.

Clean-up
--------
A few pixels are always misclassified. The thesis notes that shape from silhouette tolerates pixels falsely
marked as object (other views carve them away) but not false background, which cuts holes through the hull;
the defaults lean toward the object accordingly. :func:`clean_mask` applies, in order: an opening (removes
isolated foreground specks), a closing, optionally grown by a margin (seals cracks; a positive margin makes
the mask conservative), keeps the largest connected component(s), and fills enclosed background holes
smaller than an area.

Default τ
---------
``DEFAULT_TAU = 5``, from measurements (``tests/capture/test_segment.py`` runs the same set-ups). Lego renders
composited over a coloured background (σ = 6 levels of Gaussian noise and an 8-level gradient), one 120×120
rectangle in a corner, 6 views, IoU with the exact alpha (mean/worst):

    background     τ = 4          5              6              8              10
    blue           0.992/0.986    0.993/0.988    0.993/0.989    0.983/0.977    0.967/0.952
    green          0.993/0.987    0.994/0.989    0.995/0.990    0.995/0.991    0.919/0.867
    red            0.993/0.988    0.994/0.989    0.985/0.976    0.977/0.959    0.969/0.947
    grey           0.953/0.925    0.943/0.910    0.914/0.870    0.879/0.822    0.834/0.768

τ = 5 is the best worst case over the coloured backgrounds; larger τ starts to swallow object parts whose
colour is near the background's (bluish-grey bricks on blue), smaller τ lets the noise tail in (for
3-channel Gaussian noise d follows χ₃: P(d > 5) ≈ 1.5e-5, about 10 specks in 800×800, which the opening
removes). A grey background behind the grey bricks shows the method's limit: no τ separates colours the
object shares with the background. A dark, textured real background is not Gaussian: on the Middlebury dino
(black plus a lit cloth; rectangles on both, in 3 of the 16 views) the agreement with the README recipe
peaks at τ ≈ 15 (IoU mean 0.996, worst 0.991, with the recipe's closing), where the cloth's long tail is
inside the model. At τ = 5 the lit cloth next to the object is kept as object, while not one pixel the
recipe's threshold calls object becomes background: the error the hull tolerates, not the one it does not.
So the default stays at 5, and such captures pass a larger ``--tau``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from strata.core.errors import InputError
from strata.core.images import alpha_mask

DEFAULT_TAU = 5.0
DEFAULT_NOISE_FLOOR = 2.0
MIN_RECT_PIXELS = 10


MAX_RADIUS = 200  # pixels: the largest opening, closing and |grow| radius (a disk of 401² pixels)


@dataclass(frozen=True)
class SegmentConfig:
    """How to turn a background model into a silhouette.

    ``tau``: threshold on the whitened distance (standard deviations). ``noise_floor``: least variance per
    eigen-axis, in squared code values. ``open_radius``/``close_radius``: disk radii in pixels of the
    opening and closing (0 = skip). ``keep_components``: how many of the largest 8-connected components to
    keep (0 = all); ``min_component_area``: drop components smaller than this many pixels.
    ``fill_holes_area``: fill enclosed background regions smaller than this many pixels (0 = none; regions
    touching the image border are never filled). ``grow``: margin in pixels by which the closing dilates
    more (> 0, a conservative mask) or erodes more (< 0) than it erodes or dilates.
    """

    tau: float = DEFAULT_TAU
    noise_floor: float = DEFAULT_NOISE_FLOOR
    open_radius: int = 1
    close_radius: int = 2
    keep_components: int = 1
    min_component_area: int = 0
    fill_holes_area: int = 0
    grow: int = 0

    def __post_init__(self) -> None:
        if not self.tau > 0:
            raise InputError("segment", "tau", f"must be positive, got {self.tau}")
        if not self.noise_floor > 0:
            raise InputError("segment", "noise_floor", f"must be positive, got {self.noise_floor}")
        for name in ("open_radius", "close_radius", "keep_components", "min_component_area", "fill_holes_area"):
            if getattr(self, name) < 0:
                raise InputError("segment", name, f"must be ≥ 0, got {getattr(self, name)}")
        for name in ("open_radius", "close_radius", "grow"):
            if abs(getattr(self, name)) > MAX_RADIUS:
                raise InputError("segment", name, f"{getattr(self, name)} pixels is beyond the ±{MAX_RADIUS} a "
                                 "morphology radius may have")


@dataclass(frozen=True)
class Rect:
    """A rectangle of pixels ``x0 ≤ x < x1``, ``y0 ≤ y < y1`` (half-open, like array slices; x right, y down)."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def area(self) -> int:
        return max(self.x1 - self.x0, 0) * max(self.y1 - self.y0, 0)

    def __str__(self) -> str:
        return f"{self.x0},{self.y0},{self.x1},{self.y1}"


def colour_channels(pixels: np.ndarray) -> np.ndarray:
    """The colour part of an H×W×C image as float64 H×W×C' (alpha dropped; a 2-D array is one channel)."""
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4):
        raise InputError("segment", "image", f"expected an H×W×C image with C in 1..4, got shape {pixels.shape}")
    keep = 3 if pixels.shape[2] >= 3 else 1
    return pixels[:, :, :keep].astype(np.float64)


def crop(pixels: np.ndarray, rect: Rect, source: str | os.PathLike = "segment") -> np.ndarray:
    """The colours inside ``rect`` as an N×C' array; InputError (naming ``source``) if it is empty, too small
    or not inside the image."""
    h, w = pixels.shape[:2]
    if not (0 <= rect.x0 < rect.x1 <= w and 0 <= rect.y0 < rect.y1 <= h):
        raise InputError(source, "background rectangle",
                         f"{rect} is not a non-empty rectangle inside the {w}×{h} image")
    if rect.area < MIN_RECT_PIXELS:
        raise InputError(source, "background rectangle",
                         f"{rect} holds {rect.area} pixels, fewer than the {MIN_RECT_PIXELS} needed")
    colours = colour_channels(pixels)
    return colours[rect.y0:rect.y1, rect.x0:rect.x1].reshape(-1, colours.shape[2])


@dataclass(frozen=True)
class BackgroundModel:
    """Mean colour ``mean`` (C'), eigenvectors ``axes`` (C'×C', one per column) and eigenvalues ``variances``
    (C', ascending, as measured) of the background colours, plus the floor applied when whitening."""

    mean: np.ndarray
    axes: np.ndarray
    variances: np.ndarray
    noise_floor: float = DEFAULT_NOISE_FLOOR

    @property
    def whitening(self) -> np.ndarray:
        """The C'×C' matrix W = E λ^{-1/2} (floored λ), so that d(c) = ‖(c − c̄) W‖ for a row colour c."""
        return self.axes / np.sqrt(np.maximum(self.variances, self.noise_floor))

    def distance(self, pixels: np.ndarray) -> np.ndarray:
        """Whitened distance d of every pixel of an H×W×C image from the background (float32 H×W)."""
        colours = colour_channels(pixels)
        if colours.shape[2] != self.mean.shape[0]:
            raise InputError("segment", "image", f"has {colours.shape[2]} colour channels but the background "
                             f"model was fitted on {self.mean.shape[0]}")
        centred = (colours - self.mean).astype(np.float32)
        return np.linalg.norm(centred @ self.whitening.astype(np.float32), axis=2)


def fit_background(samples: Sequence[np.ndarray], noise_floor: float = DEFAULT_NOISE_FLOOR) -> BackgroundModel:
    """Fit the background model to colour samples: N_i×C' arrays (e.g. from :func:`crop`), pooled."""
    if not samples:
        raise InputError("segment", "background", "no background pixels given")
    if len({s.shape[1] for s in samples}) != 1:
        raise InputError("segment", "background", "the rectangles come from images with different channel counts")
    colours = np.concatenate([np.asarray(s, dtype=np.float64) for s in samples], axis=0)
    if colours.shape[0] < MIN_RECT_PIXELS:
        raise InputError("segment", "background", f"{colours.shape[0]} pixels, fewer than {MIN_RECT_PIXELS}")
    mean = colours.mean(axis=0)
    centred = colours - mean
    cov = centred.T @ centred / (colours.shape[0] - 1)
    variances, axes = np.linalg.eigh(cov)
    return BackgroundModel(mean, axes, np.maximum(variances, 0.0), noise_floor)


def fit_background_rects(views: Sequence[tuple[np.ndarray, Rect]], noise_floor: float = DEFAULT_NOISE_FLOOR,
                         sources: Sequence[str | os.PathLike] | None = None) -> BackgroundModel:
    """Fit the background model to the pixels of rectangles, each in its own image (``(pixels, rect)``).

    ``sources`` (one per view) names the images in errors about their rectangles.
    """
    names = sources if sources is not None else ["segment"] * len(views)
    return fit_background([crop(pixels, rect, src) for (pixels, rect), src in zip(views, names, strict=True)],
                          noise_floor)


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _morph(mask: np.ndarray, op: int, radius: int) -> np.ndarray:
    """Binary dilation/erosion/opening with a disk; outside the image counts as neutral (OpenCV's default
    border, as in Matlab), so an object cut by the frame is not eroded from its cut edge."""
    if radius <= 0:
        return mask
    return cv2.morphologyEx(mask.astype(np.uint8), op, _disk(radius)).astype(bool)


def keep_largest(mask: np.ndarray, count: int = 1, min_area: int = 0) -> np.ndarray:
    """The ``count`` largest 8-connected components of ``mask`` (all when 0) that have ≥ ``min_area`` pixels."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(-areas, kind="stable")
    if count > 0:
        order = order[:count]
    keep = np.zeros(n, dtype=bool)
    keep[1 + order[areas[order] >= min_area]] = True
    return keep[labels]


def fill_holes(mask: np.ndarray, max_area: int) -> np.ndarray:
    """Fill the background regions enclosed by ``mask`` (not touching the border) with < ``max_area`` pixels."""
    if max_area <= 0:
        return mask
    _, labels, stats, _ = cv2.connectedComponentsWithStats((~mask).astype(np.uint8), connectivity=4)
    h, w = mask.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    inside = (x > 0) & (y > 0) & (x + stats[:, cv2.CC_STAT_WIDTH] < w) & (y + stats[:, cv2.CC_STAT_HEIGHT] < h)
    fill = inside & (stats[:, cv2.CC_STAT_AREA] < max_area)
    fill[0] = False  # label 0 is the object itself
    return mask | fill[labels]


def clean_mask(mask: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """Opening; closing grown by ``grow``; largest components; hole filling (in this order, see the module doc).

    The closing and the margin are one dilation by ``close_radius + max(grow, 0)`` followed by one erosion by
    ``close_radius + max(-grow, 0)``: the form of the Middlebury recipe, so that ``close_radius=7, grow=3,
    open_radius=0, keep_components=0`` applied to the bare threshold gives :func:`threshold_recipe` exactly.
    """
    mask = _morph(mask, cv2.MORPH_OPEN, config.open_radius)
    mask = _morph(mask, cv2.MORPH_DILATE, config.close_radius + max(config.grow, 0))
    mask = _morph(mask, cv2.MORPH_ERODE, config.close_radius + max(-config.grow, 0))
    if config.keep_components > 0 or config.min_component_area > 0:
        mask = keep_largest(mask, config.keep_components, config.min_component_area)
    return fill_holes(mask, config.fill_holes_area)


def segment(pixels: np.ndarray, model: BackgroundModel, config: SegmentConfig | None = None) -> np.ndarray:
    """Object mask (bool H×W, True = object) of an image: pixels with d ≥ τ, then :func:`clean_mask`."""
    config = config or SegmentConfig()
    return clean_mask(model.distance(pixels) >= config.tau, config)


RECIPE_DILATE, RECIPE_ERODE = 10, 7  # the recipe's disk radii: its masks are 3 px wider than the object


def threshold_recipe(image: np.ndarray, threshold: float = 0.19, dilate: int = RECIPE_DILATE,
                     erode: int = RECIPE_ERODE) -> np.ndarray:
    """The Middlebury dino README recipe: grey value > ``threshold`` (0..1), dilate, then erode (disk radii, px).

    Grey is Matlab's ``rgb2gray`` weighting (0.2989 R + 0.5870 G + 0.1140 B) of the 8-bit code values, as the
    recipe was written for Matlab. Dilating more than eroding makes the mask deliberately conservative (here
    3 px wider than the thresholded object) and closes gaps up to about 2·erode pixels.
    """
    colours = colour_channels(image)
    grey = colours[:, :, 0] if colours.shape[2] == 1 else colours @ np.array([0.2989, 0.5870, 0.1140])
    mask = _morph(grey > threshold * 255.0, cv2.MORPH_DILATE, dilate)
    return _morph(mask, cv2.MORPH_ERODE, erode)


def mask_from_alpha(pixels: np.ndarray, source: str | os.PathLike = "segment") -> np.ndarray:
    """The silhouette stored in an RGBA image's alpha channel (alpha ≥ 128); InputError when there is none."""
    mask = alpha_mask(pixels)
    if mask is None:
        raise InputError(source, "alpha", f"the image has {pixels.shape[2]} channels, no alpha channel")
    return mask
