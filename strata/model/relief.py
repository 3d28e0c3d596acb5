"""A relief over a fixed-camera model's quad: the meso tier of a three-tier model from a height field (§6.2),
and the whole relief route from a multi-light capture (:func:`build_relief`).

The quad (:mod:`strata.model.image_plane`) lies in the surface frame's plane z = 0 with its normal +z, so a
height field h (H×W, model units, texel (i, j) at the texture's pixel (i, j)) is a displacement map over it
directly: the surface is S(u, v) = P(u, v) + h(u, v) e_z. Its unit normals follow from the height's slopes in
texels (the pitch Δ = √(Δx Δy), Δx = quad width / W, Δy = quad height / H; rows run down the image, −y):
n ∝ (−∂h/∂column, ∂h/∂row, Δ) by central differences. Each of the quad's two triangles gets the height's range over
the whole map as its (min, max): a tight, always valid bound for the ray caster.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import DisplacementMap
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import SURFACE_FROM_CAMERA, ImagePlane
from strata.model.normal_integration import height_to_normals, integrate_normals
from strata.model.photometric_stereo import NormalEstimate, l2_normals, robust_normals
from strata.model.relightable import DEFAULT_BUDGET, RelightFitReport, fit_relightable_report


def relief_displacement(quad: TriangleMesh, height: np.ndarray, normals: np.ndarray | None = None
                        ) -> DisplacementMap:
    """The displacement map of ``height`` (H, W; model units along +z) over a fixed-camera model's ``quad``;
    ``normals`` (H, W, 3, surface frame) default to the height's own
    (:func:`strata.model.normal_integration.height_to_normals` of the height in texels)."""
    height = np.asarray(height, np.float32)
    if height.ndim != 2 or min(height.shape) < 2:
        raise InputError("relief", "height", f"expected an H×W height field (H, W ≥ 2), got shape {height.shape}")
    if not np.isfinite(height).all():
        raise InputError("relief", "height", f"{int((~np.isfinite(height)).sum())} texel(s) are not finite")
    if quad.normals is None or quad.uvs is None or not np.allclose(quad.normals, [0, 0, 1]) \
            or np.abs(quad.positions[:, 2]).max() > 0:
        raise InputError("relief", "quad", "the base must be a fixed-camera model's quad (z = 0, normal +z, UVs)")
    lo, hi = quad.bounds()
    pitch = ((hi[0] - lo[0]) / height.shape[1], (hi[1] - lo[1]) / height.shape[0])
    if normals is None:
        normals = height_to_normals(height / np.sqrt(pitch[0] * pitch[1]))
    normals = np.asarray(normals, np.float32)
    if normals.shape != (*height.shape, 3):
        raise InputError("relief", "normals", f"expected shape {(*height.shape, 3)}, got {normals.shape}")
    face_range = np.tile(np.float32([height.min(), height.max()]), (len(quad.faces), 1))
    return DisplacementMap(quad, height, normals, face_range, 1.0, 0.0, float(np.abs(height).max()))


@dataclass(frozen=True, eq=False)
class Relief:
    """A three-tier relief model of a fixed-camera capture: the ``displacement`` over the image plane's quad,
    its light-dependent ``appearance`` (stored planes) over the same quad, the photometric-stereo ``normals``
    (with ``valid``), the height in texels, and the fit's report."""

    displacement: DisplacementMap
    appearance: DynamicModel
    normals: NormalEstimate
    height_texels: np.ndarray
    report: RelightFitReport


def photos_through_relief(images: np.ndarray, plane: ImagePlane, height: np.ndarray) -> np.ndarray:
    """The photos resampled to the relief's texels: texel (i, j) is the base point P of the quad, its surface
    point S = P + h e_z (surface frame), and the photo is sampled where the capture's camera sees S. On the flat
    quad texel and pixel coincide; a relief seen in perspective moves each surface point by about h / D of its
    distance from the principal point, which the appearance must follow.

    The texels sit on a grid fixed in the base plane, so a raised surface, nearer the camera, is magnified by
    D / (D − h) and the texels on it are sparser than the photo's pixels (UW buddha: 0.84 texel a pixel); a
    renderer at the capture's view then samples the texture bilinearly between them again. The photo is
    therefore sampled by a cubic B-spline (interpolating, sharper than bilinear: bilinear on both sides lost
    2 dB more of the photo's detail on the buddha), clamped at 0 where its ringing undershoots."""
    camera, (m, h, w) = plane.camera, images.shape[:3]
    lo, hi = plane.quad().bounds()
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    surface = np.stack([lo[0] + (cols + 0.5) * (hi[0] - lo[0]) / w, hi[1] - (rows + 0.5) * (hi[1] - lo[1]) / h,
                        np.asarray(height, np.float64)], axis=-1)
    in_camera = surface @ SURFACE_FROM_CAMERA + [0.0, 0.0, plane.depth]
    pixels = in_camera @ camera.K.T
    u, v = pixels[..., 0] / pixels[..., 2], pixels[..., 1] / pixels[..., 2]
    out = np.empty_like(images, dtype=np.float32)
    for i in range(m):
        for c in range(images.shape[3]):
            out[i, ..., c] = ndimage.map_coordinates(images[i, ..., c], [v, u], order=3, mode="nearest")
    return np.maximum(out, 0.0, out=out)


def build_relief(images: np.ndarray, lights: np.ndarray, plane: ImagePlane, mask: np.ndarray | None = None,
                 normals_method: str = "l1", integration: str = "auto", basis: tuple[int, int, int] | None = None,
                 budget: float = DEFAULT_BUDGET) -> Relief:
    """The relief route (thesis §6.2) from linear RGB ``images`` (m, H, W, 3) under surface-frame ``lights``:
    photometric-stereo normals (:mod:`strata.model.photometric_stereo`, ``normals_method`` "l2" or a robust
    one), their height (:mod:`strata.model.normal_integration`, in texels, scaled to the quad's units, its
    lowest valid point on the base and the pixels without a normal there too), the
    displacement over the image plane's quad, and the relightable dynamic texture of the photos resampled
    through the relief (:func:`photos_through_relief`), its basis chosen as ``strata relight build`` does."""
    images = np.asarray(images, np.float32)
    estimate = (l2_normals(images, lights, mask=mask) if normals_method == "l2"
                else robust_normals(images, lights, method=normals_method, mask=mask))
    texels = integrate_normals(estimate.normals, estimate.valid, method=integration)
    # the lowest point of the object on the base plane, the rest above it (toward the camera): a surface below
    # the quad would be missed by the rays near the image's edge, which leave the quad's prisms first
    texels = np.where(estimate.valid, texels - texels[estimate.valid].min(), 0.0).astype(np.float32)
    quad = plane.quad()
    lo, hi = quad.bounds()
    pitch = float(np.sqrt((hi[0] - lo[0]) / images.shape[2] * (hi[1] - lo[1]) / images.shape[1]))
    height = texels * pitch
    normals = np.where(estimate.valid[..., None], estimate.normals, np.float32([0, 0, 1]))
    displacement = relief_displacement(quad, height, normals)
    resampled = photos_through_relief(images, plane, height)
    config = DynamicTextureConfig() if basis is None else DynamicTextureConfig(basis=basis)
    model, report = fit_relightable_report(resampled, lights, config, basis="auto" if basis is None else None,
                                           budget=budget)
    appearance = replace(model.stored(), mesh=quad, fit=report.record())
    return Relief(displacement, appearance, estimate, texels, report)
