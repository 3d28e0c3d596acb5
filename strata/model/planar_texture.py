"""Planar view variation: photos of a nearly flat object rectified into one square texture, and a view-dependent
dynamic texture on one quad fitted to them (thesis §4.7.2, Fig. 4.5), against flat texture mapping.

**Plate frame.** x right, y up, the plate in z = 0 facing +z; the textured square is [−1, 1]², which is the
model's mesh :func:`strata.core.mesh.quad` (2, 2) (its UV (0, 0) at (−1, +1), v downward), so the plate
frame *is* the model frame. Texel (row r, col c) of the S×S texture is centred at
x = −1 + 2(c + ½)/S, y = 1 − 2(r + ½)/S; in OpenCV pixel coordinates (centres at integers) the plate point
(x, y) is at texture pixel ``A (x, y, 1)ᵀ`` with the affine ``A = [[S/2, 0, S/2 − ½], [0, −S/2, S/2 − ½],
[0, 0, 1]]``.

**Markers.** The square's corners carry flat discs: saturated blue at (−1, +1) (the texture's top-left) and
saturated red at the other three. In the sRGB 8-bit photo a pixel is red when R ≥ 90 and G, B ≤ 0.45 R
(blue likewise with B); 8-connected components of at least ``MIN_MARKER_AREA`` pixels, after a 3×3 dilation
that rejoins a marker broken by a stray pixel, are markers. A
marker's pixel is the centroid of the weights ``max(e − 0.3 e_max, 0)`` over its neighbourhood, e the linear
excess of the marker's component over the larger other one (R − max(G, B) for red): a disc pixel mixes the
marker and its surround in proportion to its coverage, so e is affine in the coverage and the weights follow
it while ignoring weakly tinted paint (a binary centroid of a disc a few pixels wide is off by up to ~1 px,
this by ~0.2 px on the synthetic set). The centroid of a small disc's image is the image of its centre up to
a perspective bias of order r²/D², far below a pixel. Exactly one blue and three red are required. Seen from
the plate's front the image is not mirrored, and the corners (−1, +1) → (+1, +1) → (+1, −1) → (−1, −1) run
with increasing angle atan2(v − v̄, u − ū) around their mean (image v points down), so the red ones are
ordered by that angle starting from the blue one.

**Homography and rectification.** The four corners' texture pixels ``A p_i`` and photo pixels ``u_i`` give
the homography ``H`` (texture pixel → photo pixel, ``cv2.getPerspectiveTransform``); the texture is
``T(q) = I(H q)``, sampled bilinearly in linear light (``cv2.warpPerspective`` with ``WARP_INVERSE_MAP`` on the
sRGB-decoded float image). A texel is valid when ``H q`` falls where bilinear sampling reads only real
pixels, ``0 ≤ u ≤ W − 1`` and ``0 ≤ v ≤ H − 1``; the others are missing for the fit.

**View direction.** With the cameras known, a photo's view direction in the plate frame is ``C / |C|``, C the
camera centre (the plate's centre is the origin): one direction per photo, as the fit needs one coefficient
vector per photo. Without cameras but with known intrinsics K, the plate→photo homography
``G = H A`` equals ``λ K [r₁ r₂ t]`` for plate points (x, y, 0): with ``λ = 1/|K⁻¹ g₁|``, ``r₁ = λ K⁻¹ g₁``,
``r₂ = λ K⁻¹ g₂``, ``t = λ K⁻¹ g₃`` (sign chosen so the plate is in front, t_z > 0) and ``r₃ = r₁ × r₂``,
the centre is ``C = −Rᵀ t`` (:func:`pose_from_homography`; R is orthonormalised by SVD, as noise makes
r₁, r₂ slightly non-orthogonal).

**Models.** The view-dependent model is the dynamic texture (:mod:`strata.model.dynamic_texture`) of the
rectified textures, its coefficients interpolated over the view directions by the cubic RBF and baked into
a hemispherical octahedral LUT (:mod:`strata.model.direction_lut`), on ``quad(2, 2)`` with parameter "view".
The flat baseline is the same with no basis images: the mean rectified texture (over each texel's valid
views), what ordinary texture mapping of the plate would show from every direction.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from strata.capture.capture import Capture
from strata.core.camera import Camera
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.mesh import quad
from strata.model.direction_lut import build_lut, fit
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig, fit_dynamic_texture

PLATE_CORNERS = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])  # texture TL, TR, BR, BL
MIN_MARKER_AREA = 3
SATURATION = 0.45  # the other two components at most this fraction of the marker's
MIN_LEVEL = 90
PEAK_FRACTION = 0.3
LUT_RESOLUTION = 32
DEFAULT_SIZE = 128


def marker_masks(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boolean H×W masks of saturated red and saturated blue pixels of an sRGB 8-bit image."""
    rgb = np.asarray(pixels)[..., :3].astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    red = (r >= MIN_LEVEL) & (g <= SATURATION * r) & (b <= SATURATION * r)
    blue = (b >= MIN_LEVEL) & (r <= SATURATION * b) & (g <= SATURATION * b)
    return red, blue


def _blobs(mask: np.ndarray, excess: np.ndarray) -> np.ndarray:
    """Refined centroids (n, 2) of the 8-connected components of ``mask`` with at least MIN_MARKER_AREA pixels.

    Each is the centroid of the weights max(e − ``PEAK_FRACTION`` e_max, 0) of the marker colour's linear excess
    e over its box grown by half its size (at least 2 px), e_max the box's largest e (see the module docstring).
    """
    joined = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8))  # one marker broken by a pixel stays one
    count, labels, stats, _ = cv2.connectedComponentsWithStats(joined, connectivity=8)
    areas = np.bincount(labels[mask], minlength=count)  # marker-coloured pixels of each component
    points = []
    for (col, row, w, h, _), area in zip(stats[1:], areas[1:], strict=True):
        if area < MIN_MARKER_AREA:
            continue
        grow = max(2, (max(w, h) + 1) // 2)
        r0, r1 = max(row - grow, 0), min(row + h + grow, mask.shape[0])
        c0, c1 = max(col - grow, 0), min(col + w + grow, mask.shape[1])
        e = excess[r0:r1, c0:c1]
        weight = np.clip(e - PEAK_FRACTION * e.max(), 0.0, None)
        rows, cols = np.mgrid[r0:r1, c0:c1]
        points.append([(weight * cols).sum() / weight.sum(), (weight * rows).sum() / weight.sum()])
    return np.array(points).reshape(-1, 2)


def detect_corners(pixels: np.ndarray, source: str | object = "image") -> np.ndarray:
    """The four corners' pixels (4×2, :data:`PLATE_CORNERS` order) from the markers of an sRGB 8-bit image.

    Raises :class:`InputError` naming ``source`` unless exactly one blue and three red markers are found.
    """
    red_mask, blue_mask = marker_masks(pixels)
    linear = srgb_to_linear(np.asarray(pixels)[..., :3] / 255.0)
    red = _blobs(red_mask, linear[..., 0] - linear[..., 1:].max(axis=-1))
    blue = _blobs(blue_mask, linear[..., 2] - linear[..., :2].max(axis=-1))
    if len(red) != 3 or len(blue) != 1:
        raise InputError(source, "markers", f"found {len(blue)} blue and {len(red)} red marker(s); need the plate's "
                         "1 blue and 3 red corner markers")
    points = np.vstack([blue, red])
    centre = points.mean(axis=0)
    angle = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0])
    order = np.argsort((angle - angle[0]) % (2 * math.pi), kind="stable")
    return points[order]


def plate_to_texture(size: int) -> np.ndarray:
    """The affine A (3×3): plate point (x, y, 1) → texture pixel (col, row, 1), pixel centres at integers."""
    s = size / 2.0
    return np.array([[s, 0.0, s - 0.5], [0.0, -s, s - 0.5], [0.0, 0.0, 1.0]])


def texture_homography(corners: np.ndarray, size: int) -> np.ndarray:
    """H (3×3): texture pixel → photo pixel, from the four corners' photo pixels (4×2, PLATE_CORNERS order)."""
    tex = (np.column_stack([PLATE_CORNERS, np.ones(4)]) @ plate_to_texture(size).T)[:, :2]
    return cv2.getPerspectiveTransform(tex.astype(np.float32), np.asarray(corners, np.float32))


def rectify(linear: np.ndarray, homography: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The S×S×3 float32 texture ``T(q) = I(H q)`` of a linear RGB photo, and its validity mask (S×S bool)."""
    image = np.ascontiguousarray(linear, dtype=np.float32)
    texture = cv2.warpPerspective(image, homography, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                  borderMode=cv2.BORDER_REPLICATE)
    rows, cols = np.mgrid[:size, :size].astype(np.float64)
    q = np.stack([cols, rows, np.ones_like(cols)], -1) @ homography.T
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]
        valid = (q[..., 2] > 0) & (u >= 0) & (u <= image.shape[1] - 1) & (v >= 0) & (v <= image.shape[0] - 1)
    return texture, valid


def view_direction(camera: Camera, source: str | object = "camera") -> np.ndarray:
    """Unit plate-frame direction from the plate's centre toward the camera; the camera must face the front."""
    c = camera.centre
    if not c[2] > 0:
        raise InputError(source, f"{camera.name or 'camera'}.centre", f"at z = {c[2]:.3g}: the camera must be in "
                         "front of the plate (z > 0)")
    return c / np.linalg.norm(c)


def pose_from_homography(plate_homography: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of the camera from the plate→photo homography G (plate (x, y, 1) → pixel) and intrinsics K."""
    m = np.linalg.solve(np.asarray(K, np.float64), np.asarray(plate_homography, np.float64))
    m = m / np.linalg.norm(m[:, 0])
    if m[2, 2] < 0:
        m = -m
    r = np.column_stack([m[:, 0], m[:, 1], np.cross(m[:, 0], m[:, 1])])
    u, _, vt = np.linalg.svd(r)
    R = u @ vt
    if np.linalg.det(R) < 0:
        R = u @ np.diag([1.0, 1.0, -1.0]) @ vt
    return R, m[:, 2]


@dataclass(frozen=True, eq=False)
class PlanarViews:
    """Rectified photos: linear RGB textures (m, S, S, 3) float32, validity masks (m, S, S), unit plate-frame
    view directions (m, 3), the photos' corner pixels (m, 4, 2) and names."""

    textures: np.ndarray
    valid: np.ndarray
    directions: np.ndarray
    corners: np.ndarray
    names: list[str]

    def __len__(self) -> int:
        return len(self.names)


def rectify_capture(capture: Capture, indices: Sequence[int] | None = None, size: int = DEFAULT_SIZE,
                    progress: Callable[[], None] | None = None) -> PlanarViews:
    """Detect the markers in each chosen photo of ``capture``, rectify it into an S×S texture and take its view
    direction from its camera."""
    if size < 4:
        raise InputError("texture", "size", f"{size} texels: need at least 4")
    indices = list(range(len(capture))) if indices is None else list(indices)
    textures = np.empty((len(indices), size, size, 3), np.float32)
    valid = np.empty((len(indices), size, size), bool)
    directions, corners = np.empty((len(indices), 3)), np.empty((len(indices), 4, 2))
    for n, i in enumerate(indices):
        pixels = capture.image(i)[..., :3]
        corners[n] = detect_corners(pixels, capture.images[i])
        homography = texture_homography(corners[n], size)
        textures[n], valid[n] = rectify(srgb_to_linear(pixels / 255.0), homography, size)
        directions[n] = view_direction(capture.cameras[i], capture.source)
        if progress is not None:
            progress()
    return PlanarViews(textures, valid, directions, corners, [capture.images[i].name for i in indices])


def _masks(views: PlanarViews) -> np.ndarray | None:
    return None if views.valid.all() else views.valid


def fit_planar(views: PlanarViews, config: DynamicTextureConfig | None = None,
               lut_resolution: int = LUT_RESOLUTION) -> DynamicModel:
    """The view-dependent dynamic texture on ``quad(2, 2)``: coefficients over the view direction (hemisphere)."""
    config = config or DynamicTextureConfig()
    if max(config.basis) >= len(views):
        raise InputError("--basis", "basis", f"at most {len(views) - 1} basis images from {len(views)} views")
    texture = fit_dynamic_texture(lambda i: views.textures[i], len(views), config, _masks(views))
    coefficients = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    lut = build_lut(fit(views.directions, coefficients), lut_resolution, "hemisphere") if coefficients.shape[1] \
        else None
    return DynamicModel(quad(2.0, 2.0), texture, lut, "view")


def fit_flat(views: PlanarViews, factor: tuple[int, int, int] = DynamicTextureConfig().factor) -> DynamicModel:
    """Flat texture mapping: the mean rectified texture on ``quad(2, 2)``, the same from every direction."""
    texture = fit_dynamic_texture(lambda i: views.textures[i], len(views),
                                  DynamicTextureConfig(basis=(0, 0, 0), factor=factor), _masks(views))
    return DynamicModel(quad(2.0, 2.0), texture, None, "view")
