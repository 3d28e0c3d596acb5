"""A relief over a fixed-camera model's image plane: the meso tier of a three-tier model from a height field
(§6.2), and the whole relief route from a multi-light capture (:func:`build_relief`).

Two displacements of a height field, each its own function (neither takes the other's base):

* :func:`projective_displacement` (an :class:`~strata.model.image_plane.ImagePlane`): what ``strata relief
  build`` writes, each texel raised along its own pixel's ray over a grid base (below);
* :func:`height_field_displacement` (a quad :class:`~strata.core.mesh.TriangleMesh`): the plain +z height field
  over one rectangle, each of its two triangles with the height's whole range as its (min, max): the base the
  single-rectangle ``planar`` caster (§5.2.1) draws, and the simplest three-tier object for tests and benches.

**Projective displacement.** The image plane (:mod:`strata.model.image_plane`) lies in the surface frame's
plane z = 0, seen by the capture's camera from its centre c = (0, 0, D). A height field h (H×W, model units along
+z, texel (i, j) at the photos' pixel (i, j)) displaces each base point P = (p_x, p_y, 0) toward the camera, along
N(P) = (c − P) / D = (−p_x / D, −p_y / D, 1):

    S = P + h N = (p_x (1 − h/D), p_y (1 − h/D), h) = P + (h / D) (c − P),

a point of the ray through P: the capture's camera sees texel (i, j) at pixel (i, j) whatever the height. So
photometric stereo's per-pixel normals and heights, and the photos themselves, are the relief's texels as they
are, and the appearance is the DT-only model's own fit. (Displacing along +z instead, as a plain height field
does (:func:`height_field_displacement`), moves the raised surface off its ray by h / D of its distance from the
principal point and magnifies it by D / (D − h): at the capture's view each pixel then reads the texture between
texels, the photo resampled twice; the UW buddha lost 0.6 dB to it.) The file stores the unit vertex normals
n̂ = N / |N| (glTF's NORMAL) and the displacement along them, d = h |N| = h √(1 + (p_x² + p_y²) / D²).

**Base mesh.** A grid of ≈ ``CELL``-texel cells over the quad, two triangles each. The ray casters approximate
each prism by tetrahedra mapped affinely to texture space (§5.2.2), but the map (u, v, d) → S is bilinear (P
scaled by 1 − h/D), off by about a Δh / (4D) pixels in a cell a pixels wide whose heights span Δh; so each
triangle's (min, max) of d are its own texels' (tight volumes, :func:`strata.model.displacement_bake.
face_ranges`, widened by 10⁻³ texel so that a flat cell's prism is not flat). On the UW buddha (h up to 0.29 D)
the ``software-tetra`` caster's texture coordinates at the capture's view lie 0.22 pixel from the pixel
centres on average with 20-texel cells (0.66 with 8 rows of cells, 0.06 with 32). The normals meet at
a = ``APEX``·D, about a thousandth of D from the camera centre, off every axis (N = (a − P) / a_z): with the
apex in the camera every prism wall is a plane through it, and a pixel whose ray lay in a wall (on a cell's
diagonal) was missed by the prisms on both sides; the offset moves a texel off its ray by about 10⁻³ h.

**The caster's own look-ups.** What remains is taken up by the texture: with a ``caster`` (:func:`build_relief`),
each plane of the dynamic texture is re-fitted so that bilinear look-ups at the caster's hits read what look-ups
at the pixel centres read (:func:`strata.model.bilinear_fit.refit_lookups`; a least-squares fit, one sparse
factorisation per channel resolution), and the capture's view renders what the DT-only model renders.

Its shading normals are the photometric-stereo normals, or the height's own: n ∝ (−∂h/∂column, ∂h/∂row, Δ) by
central differences, in texels of pitch Δ = √(Δx Δy) (Δx = quad width / W, Δy = quad height / H; rows run down
the image, −y).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.bilinear_fit import DEFAULT_REGULARISATION, refit_lookups
from strata.model.displacement_bake import DisplacementMap, face_ranges
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import SURFACE_FROM_CAMERA, ImagePlane
from strata.model.normal_integration import height_to_normals, integrate_normals
from strata.model.photometric_stereo import NormalEstimate, l2_normals, robust_normals
from strata.model.relightable import DEFAULT_BUDGET, RelightFitReport, fit_relightable_report

CELL = 20  # texels a side of the base mesh's cells (module docstring)
MAX_CELLS = 128  # cells along a side at most: a 4096² relief keeps 32 k triangles
APEX = np.array([0.618e-3, 0.382e-3, 1.001])  # where the normals meet, in units of D: no pixel's ray in a prism's wall


def relief_base(plane: ImagePlane, size: tuple[int, int], cell: int = CELL) -> TriangleMesh:
    """The base mesh of a relief of ``size`` (H, W) texels over ``plane``'s quad: a grid of ≈ ``cell``-texel
    cells, its unit normals toward the capture's camera centre (module docstring), UV (0, 0) at the top-left."""
    lo, hi = plane.quad().bounds()
    rows, cols = (int(np.clip(np.ceil(n / cell), 1, MAX_CELLS)) for n in size)
    u, v = np.meshgrid(np.linspace(0.0, 1.0, cols + 1), np.linspace(0.0, 1.0, rows + 1))
    positions = np.stack([lo[0] + u * (hi[0] - lo[0]), hi[1] - v * (hi[1] - lo[1]), np.zeros_like(u)], axis=-1)
    apex = APEX * plane.depth
    toward = np.concatenate([(apex[:2] - positions[..., :2]) / apex[2], np.ones((*u.shape, 1))], axis=-1)
    corner = np.arange(u.size).reshape(u.shape)
    tl, tr, br, bl = corner[:-1, :-1].ravel(), corner[:-1, 1:].ravel(), corner[1:, 1:].ravel(), corner[1:, :-1].ravel()
    faces = np.concatenate([np.stack([tl, bl, br], 1), np.stack([tl, br, tr], 1)])  # counter-clockwise from +z
    return TriangleMesh(positions.reshape(-1, 3).astype(np.float32), faces.astype(np.int32),
                        np.stack([u, v], axis=-1).reshape(-1, 2).astype(np.float32),
                        (toward / np.linalg.norm(toward, axis=-1, keepdims=True)).reshape(-1, 3).astype(np.float32))


def _checked_height(height: np.ndarray) -> np.ndarray:
    height = np.asarray(height, np.float32)
    if height.ndim != 2 or min(height.shape) < 2:
        raise InputError("relief", "height", f"expected an H×W height field (H, W ≥ 2), got shape {height.shape}")
    if not np.isfinite(height).all():
        raise InputError("relief", "height", f"{int((~np.isfinite(height)).sum())} texel(s) are not finite")
    return height


def _checked_normals(normals: np.ndarray | None, height: np.ndarray, pitch: tuple[float, float]) -> np.ndarray:
    if normals is None:
        normals = height_to_normals(height / np.sqrt(pitch[0] * pitch[1]))
    normals = np.asarray(normals, np.float32)
    if normals.shape != (*height.shape, 3):
        raise InputError("relief", "normals", f"expected shape {(*height.shape, 3)}, got {normals.shape}")
    return normals


def height_field_displacement(quad: TriangleMesh, height: np.ndarray, normals: np.ndarray | None = None
                              ) -> DisplacementMap:
    """The plain height field ``height`` (H, W; model units along +z) over a fixed-camera model's ``quad`` (one
    rectangle at z = 0, normal +z, with UVs: :meth:`ImagePlane.quad` or a fitted model's unit quad): the surface
    S = P + h e_z, each of the two triangles with the height's whole range as its (min, max). ``normals`` (H, W,
    3, surface frame) default to the height's own (:func:`strata.model.normal_integration.height_to_normals`
    of the height in texels). Not what ``strata relief build`` writes (:func:`projective_displacement`), but the
    one base the single-rectangle ``planar`` caster draws."""
    if not isinstance(quad, TriangleMesh):
        hint = " (an image plane's relief is projective_displacement's)" if isinstance(quad, ImagePlane) else ""
        raise TypeError(f"height_field_displacement: expected a quad TriangleMesh, got {type(quad).__name__}{hint}")
    height = _checked_height(height)
    if len(quad.faces) != 2 or quad.normals is None or quad.uvs is None or not np.allclose(quad.normals, [0, 0, 1]) \
            or np.abs(quad.positions[:, 2]).max() > 0:
        raise InputError("relief", "quad", "the base must be a fixed-camera model's quad (two triangles at z = 0, "
                         "normal +z, UVs)")
    lo, hi = quad.bounds()
    normals = _checked_normals(normals, height, ((hi[0] - lo[0]) / height.shape[1], (hi[1] - lo[1]) / height.shape[0]))
    face_range = np.tile(np.float32([height.min(), height.max()]), (len(quad.faces), 1))
    return DisplacementMap(quad, height, normals, face_range, 1.0, 0.0, float(np.abs(height).max()))


def projective_displacement(plane: ImagePlane, height: np.ndarray, normals: np.ndarray | None = None,
                            cell: int = CELL) -> DisplacementMap:
    """The projective displacement map of ``height`` (H, W; model units along +z, texel = the capture's pixel)
    over ``plane``'s quad (:func:`relief_base`; stored along the unit normals, d = h |N|), what ``strata relief
    build`` writes (module docstring); ``normals`` (H, W, 3, surface frame) default to the height's own
    (:func:`strata.model.normal_integration.height_to_normals` of the height in texels). Its base is a grid
    with converging normals: the ``planar`` caster refuses it (``tetra``, ``software-tetra`` draw it)."""
    if not isinstance(plane, ImagePlane):
        hint = " (a quad's height field is height_field_displacement's)" if isinstance(plane, TriangleMesh) else ""
        raise TypeError(f"projective_displacement: expected an ImagePlane, got {type(plane).__name__}{hint}")
    height = _checked_height(height)
    if height.max() >= plane.depth:
        raise InputError("relief", "height", f"reaches {height.max():g}, at or behind the camera (depth "
                         f"{plane.depth:g})")
    (h, w), (lo, hi) = height.shape, plane.quad().bounds()
    pitch = ((hi[0] - lo[0]) / w, (hi[1] - lo[1]) / h)
    normals = _checked_normals(normals, height, pitch)
    x = lo[0] + (np.arange(w) + 0.5) * pitch[0]
    y = hi[1] - (np.arange(h) + 0.5) * pitch[1]
    apex = APEX * plane.depth
    spread = ((x[None, :] - apex[0]) ** 2 + (y[:, None] - apex[1]) ** 2) / apex[2] ** 2
    along = (height * np.sqrt(1.0 + spread)).astype(np.float32)
    base = relief_base(plane, height.shape, cell)
    # each prism a little thicker than its texels' range: a flat cell's would be flat, and the casters skip
    # degenerate tetrahedra
    pad = 1e-3 * float(np.sqrt(pitch[0] * pitch[1]))
    ranges = (face_ranges(base, along) + np.float32([-pad, pad])).astype(np.float32)
    return DisplacementMap(base, along, normals, ranges, 1.0, 0.0, float(np.abs(along).max()))


@dataclass(frozen=True, eq=False)
class Relief:
    """A three-tier relief model of a fixed-camera capture: the projective ``displacement`` over the image plane
    (:func:`projective_displacement`), its light-dependent ``appearance`` (stored planes) over the same grid
    base, the photometric-stereo ``normals`` (with ``valid``), the height in texels, and the fit's report."""

    displacement: DisplacementMap
    appearance: DynamicModel
    normals: NormalEstimate
    height_texels: np.ndarray
    report: RelightFitReport


class ReliefCaster(Protocol):
    """A displacement ray caster (``strata.render``'s ``software-tetra``: ``SoftwareTetra``): ``cast`` gives, per
    pixel of ``camera`` (which sees the map's own frame), the ``uv`` (H, W, 2) of its hit and the hit ``mask``."""

    def cast(self, dmap: DisplacementMap, camera: Camera) -> Any: ...


def capture_view(plane: ImagePlane) -> Camera:
    """The capture's camera seen from the surface frame: x_c = S s + (0, 0, D), i.e. R = S, t = (0, 0, D)."""
    c = plane.camera
    return Camera(c.K, SURFACE_FROM_CAMERA, np.array([0.0, 0.0, plane.depth]), c.width, c.height, c.name)


def fit_to_caster(model: DynamicModel, displacement: DisplacementMap, plane: ImagePlane, caster: ReliefCaster,
                  regularisation: float = DEFAULT_REGULARISATION) -> DynamicModel:
    """``model`` (fitted on the photos, texel = pixel) with its planes re-fitted so that the look-ups of
    ``caster`` at the capture's view through ``displacement`` read what the pixel centres read in it
    (:func:`strata.model.bilinear_fit.refit_lookups`)."""
    cast = caster.cast(displacement, capture_view(plane))
    hit = np.asarray(cast.mask)
    if not hit.any():
        return model
    h, w = hit.shape
    rows, cols = np.nonzero(hit)
    centres = np.stack([(cols + 0.5) / w, (rows + 0.5) / h], axis=1)
    return refit_lookups(model, centres, np.asarray(cast.uv, np.float64)[hit], regularisation)


def build_relief(images: np.ndarray, lights: np.ndarray, plane: ImagePlane, mask: np.ndarray | None = None,
                 normals_method: str = "l1", integration: str = "auto", basis: tuple[int, int, int] | None = None,
                 budget: float = DEFAULT_BUDGET, caster: ReliefCaster | None = None) -> Relief:
    """The relief route (thesis §6.2) from linear RGB ``images`` (m, H, W, 3) under surface-frame ``lights``:
    photometric-stereo normals (:mod:`strata.model.photometric_stereo`, ``normals_method`` "l2" or a robust
    one), their height (:mod:`strata.model.normal_integration`, in texels, scaled to the quad's units, its
    lowest valid point on the base and the pixels without a normal there too), its projective displacement
    over the image plane (:func:`projective_displacement`), and the relightable dynamic texture of the photos over
    it, its basis chosen as ``strata relight build`` does; with ``caster`` (``strata.render``'s
    ``SoftwareTetra()``, as the CLI passes) re-fitted to that caster's look-ups (:func:`fit_to_caster`)."""
    images = np.asarray(images, np.float32)
    estimate = (l2_normals(images, lights, mask=mask) if normals_method == "l2"
                else robust_normals(images, lights, method=normals_method, mask=mask))
    texels = integrate_normals(estimate.normals, estimate.valid, method=integration)
    # the lowest point of the object on the base plane, the rest above it (toward the camera): a surface below
    # the quad would be missed by the rays near the image's edge, which leave the quad's prisms first
    texels = np.where(estimate.valid, texels - texels[estimate.valid].min(), 0.0).astype(np.float32)
    lo, hi = plane.quad().bounds()
    pitch = float(np.sqrt((hi[0] - lo[0]) / images.shape[2] * (hi[1] - lo[1]) / images.shape[1]))
    normals = np.where(estimate.valid[..., None], estimate.normals, np.float32([0, 0, 1]))
    displacement = projective_displacement(plane, texels * pitch, normals)
    config = DynamicTextureConfig() if basis is None else DynamicTextureConfig(basis=basis)
    model, report = fit_relightable_report(images, lights, config, basis="auto" if basis is None else None,
                                           budget=budget)
    if caster is not None:
        model = fit_to_caster(model, displacement, plane, caster)
    appearance = replace(model.stored(), mesh=displacement.base, fit=report.record())
    return Relief(displacement, appearance, estimate, texels, report)
