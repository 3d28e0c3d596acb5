"""Displacement volumes, the geometry the CPU and GPU ray casters share (thesis §5.2.2, §5.4.2).

**Surface.** A displacement map over a base mesh with per-vertex unit normals nᵢ defines, for barycentrics
b of a base triangle and its texture coordinates (u, v) = Σ bᵢ uvᵢ, the surface S(b) = P(b) + d(u, v)·N(b)
with P = Σ bᵢ pᵢ and N = Σ bᵢ nᵢ (linearly interpolated, not renormalized); d is sampled as a GPU samples
(:mod:`strata.render.sampling`).

**Displacement volumes (§5.2.2).** Each base triangle sweeps a prism X(b, h) = P(b) + h·N(b), h ∈ [d_lo, d_hi],
with [d_lo, d_hi] = [−s, s] for full volumes (s = max |d|) or the triangle's own [min d, max d] for tight ones
(§5.4.2). With linearly interpolated normals the three side walls are bilinear patches and the map from X to
(b, h) is not affine. The thesis's approximation splits the prism into three tetrahedra and maps each affinely:
with the triangle's vertices sorted by their index in the vertex array, a < b < c, lower ring L (h = d_lo) and
upper ring U (h = d_hi), the tetrahedra are

    (L_a, L_b, L_c, U_c),  (L_a, L_b, U_b, U_c),  (L_a, U_a, U_b, U_c),

so the side quad over edge (i, j), i < j, is always cut along the diagonal L_i–U_j. That depends only on the
two vertex indices, so neighbouring prisms cut a shared quad the same way and their tetrahedra share faces
(Hirche et al., thesis ref. [23]). Each tetrahedron has object vertices A_k and texture vertices
T_k = (u_k, v_k, h_k); its barycentric coordinates λ = M⁻¹(X − A_0) (λ_0 = 1 − λ_1 − λ_2 − λ_3, M the edge
matrix [A_1 − A_0, A_2 − A_0, A_3 − A_0]) are "tetrahedron space", where the four faces are the planes
λ_k = 0, and the texture point is T(X) = T_0 + [T_k − T_0] λ. On a ray X(t) = o + t·r every λ_k is affine in t,
so entry and exit are plane intersections: t_in = max over the faces the ray enters through, t_out = min
over those it leaves through. The piecewise-affine map is continuous across shared faces (both tetrahedra
interpolate the same three vertices), so the approximate surface has no cracks.

Also here: the casters' options and result (:class:`RaycastOptions`, :class:`DisplacedFrame`), the object
frame and per-pixel ray set-up, the planar box of §5.2.1, and Lambert shading of a cast frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.render.sampling import sample_bilinear

if TYPE_CHECKING:
    from strata.model.displacement_bake import DisplacementMap
    from strata.model.dynamic_model import DynamicModel


# the tetrahedra of a prism as (position of the vertex in the face's index-sorted order, level 0 = d_lo / 1 = d_hi)
TETRAHEDRA = np.array([[[0, 0], [1, 0], [2, 0], [2, 1]],
                       [[0, 0], [1, 0], [1, 1], [2, 1]],
                       [[0, 0], [0, 1], [1, 1], [2, 1]]], dtype=np.int64)


@dataclass(frozen=True)
class RaycastOptions:
    """``samples``: N per tetrahedron segment (both ends included) when ``variable`` is off; with ``variable``,
    N = ⌈``samples_per_texel`` · texel length⌉ + 1 clamped to [``min_samples``, ``max_samples``] (§5.4.3).
    ``tight``: per-triangle [min d, max d] volumes (§5.4.2) instead of [−s, s]. ``exact``: solve the true surface
    with ``exact_samples`` samples per prism (validation). ``near``: nearest camera depth considered.
    GPU only (:class:`~strata.render.gpu.displacement_raycast.GpuDisplacement`, ignored here; §5.4): ``early_z``
    (a depth pre-pass of the prism bottoms culls segments behind them), ``sort`` (tetrahedra drawn front to back),
    ``silhouette_only`` (march only the prisms whose base vertices have |n·v| < ``silhouette_threshold`` or
    straddle n·v = 0; bump mapping elsewhere)."""

    samples: int = 32
    variable: bool = False
    samples_per_texel: float = 1.0
    min_samples: int = 4
    max_samples: int = 512
    tight: bool = False
    exact: bool = False
    exact_samples: int = 128
    near: float = 1e-6
    early_z: bool = False
    sort: bool = False
    silhouette_only: bool = False
    silhouette_threshold: float = 0.3

    def __post_init__(self) -> None:
        if self.samples < 2 or self.min_samples < 2 or self.max_samples < self.min_samples or self.exact_samples < 2:
            raise ValueError("sample counts must be ≥ 2 and max_samples ≥ min_samples")
        if not self.samples_per_texel > 0 or not self.near > 0:
            raise ValueError("samples_per_texel and near must be positive")
        if not 0 <= self.silhouette_threshold <= 1:
            raise ValueError("silhouette_threshold must be in [0, 1]")


@dataclass(frozen=True, eq=False)
class HitAppearance:
    """A three-tier object's dynamic texture, for a caster that colours its hits in the same pass: ``model``
    (over the map's base) and ``light``, the scene's first light in the model frame (unit; unused by a
    view-dependent texture, whose direction is per pixel toward the camera)."""

    model: DynamicModel
    light: np.ndarray


class DisplacementCaster(Protocol):
    """What every displacement technique implements (:mod:`strata.render.techniques`): ``cast`` a map's
    surface (object frame = the camera's world) into a :class:`DisplacedFrame`; ``release`` its resources.
    A caster that can colour the hits with ``appearance`` in its own pass fills ``DisplacedFrame.colour``;
    the others leave it None and the caller colours them (the CPU reference)."""

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None
             ) -> DisplacedFrame: ...

    def release(self) -> None: ...


@dataclass(frozen=True, eq=False)
class DisplacedFrame:
    """Per pixel of the displaced surface: ``depth`` H×W float32 camera z (+inf where empty), ``uv`` H×W×2
    float32 texture coordinates of the hit, ``normal`` H×W×3 float32 unit world-frame shading normal (the
    normal map at the hit, 0 where empty), ``face`` H×W int32 base triangle (−1 where empty) and ``stats``
    (counts: ``pixels`` pixel–prism pairs visited, ``segments`` ray segments searched, ``samples`` height
    look-ups, ``hits`` pixels hit); ``colour`` H×W×3 float32 linear RGB of a three-tier object's dynamic
    texture at the hits, when the caster computed it (else None)."""

    depth: np.ndarray
    uv: np.ndarray
    normal: np.ndarray
    face: np.ndarray
    stats: dict[str, int] = field(default_factory=dict)
    colour: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        return np.isfinite(self.depth)


def prism_tetrahedra(faces: np.ndarray) -> np.ndarray:
    """(F, 3, 4, 2) int64: per face, its three tetrahedra as (global vertex index, level) with level 0 the
    lower (d_lo) and 1 the upper (d_hi) ring, split by vertex index order (see the module docstring)."""
    s = np.sort(np.asarray(faces, dtype=np.int64), axis=1)
    out = np.empty((len(s), 3, 4, 2), dtype=np.int64)
    out[..., 0] = s[:, TETRAHEDRA[..., 0]]
    out[..., 1] = TETRAHEDRA[..., 1]
    return out


def object_frame(transform: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The 4×4 object → world transform's linear part L and translation (identity when None)."""
    if transform is None:
        return np.eye(3), np.zeros(3)
    m = np.asarray(transform, dtype=np.float64)
    if m.shape != (4, 4) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise ValueError("transform must be an affine 4×4 matrix with last row (0, 0, 0, 1)")
    if abs(np.linalg.det(m[:3, :3])) < 1e-12:
        raise ValueError("transform is singular")
    return m[:3, :3], m[:3, 3]


def ray_setup(camera: Camera, linear: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Object-space ray origin and the 3×3 map (x, y, 1) → object-space direction with camera z 1 per unit."""
    l_inv = np.linalg.inv(linear)
    origin = l_inv @ (camera.centre - offset)
    pixel_to_dir = l_inv @ camera.R.T @ np.linalg.inv(camera.K)
    return np.ascontiguousarray(origin), np.ascontiguousarray(pixel_to_dir)


def volume_bounds(dmap: DisplacementMap, tight: bool) -> np.ndarray:
    """(F, 2) [d_lo, d_hi] per face, padded so no prism is flat (a flat one has no tetrahedron-space map)."""
    scale = float(dmap.scale)
    positions = np.asarray(dmap.base.positions, np.float64)
    pad = max(1e-3 * scale, 1e-6 * float(np.linalg.norm(positions.max(0) - positions.min(0))))
    n = len(dmap.base.faces)
    if tight:
        rng = np.asarray(dmap.face_range, dtype=np.float64).reshape(n, 2)
        return np.column_stack([rng[:, 0] - pad, rng[:, 1] + pad])
    return np.tile([-scale - pad, scale + pad], (n, 1))


def finish_frame(dmap_normals: np.ndarray, depth: np.ndarray, uv: np.ndarray, face: np.ndarray, linear: np.ndarray,
            stats: dict[str, int]) -> DisplacedFrame:
    """Look the shading normal up at the hits, rotate it into the world frame (L⁻ᵀ n) and pack the frame."""
    H, W = depth.shape
    normal = np.zeros((H, W, 3), dtype=np.float32)
    hit = np.isfinite(depth)
    if hit.any():
        n_obj = sample_bilinear(np.ascontiguousarray(dmap_normals, np.float32),
                                np.ascontiguousarray(uv[hit], np.float32)).astype(np.float64)
        n_world = n_obj @ np.linalg.inv(linear)
        n_world /= np.maximum(np.linalg.norm(n_world, axis=1, keepdims=True), 1e-30)
        normal[hit] = n_world
    stats = {**stats, "hits": int(hit.sum())}
    return DisplacedFrame(depth.astype(np.float32), uv.astype(np.float32), normal, face, stats)


def tetrahedron_maps(dmap: DisplacementMap, bounds: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per face and tetrahedron: object vertices (F, 3, 4, 3), M⁻¹ (F, 3, 3, 3), G = [T_k − T_0] M⁻¹
    (F, 3, 3, 3), T_0 (F, 3, 3); a degenerate tetrahedron gets M⁻¹ = 0 (never entered)."""
    mesh = dmap.base
    p = np.asarray(mesh.positions, np.float64)
    n = np.asarray(mesh.normals, np.float64)
    uvs = np.asarray(mesh.uvs, np.float64)
    tets = prism_tetrahedra(mesh.faces)
    g, level = tets[..., 0], tets[..., 1]
    h = np.take_along_axis(np.broadcast_to(bounds[:, None, None, :], (*g.shape, 2)), level[..., None], -1)[..., 0]
    X = p[g] + h[..., None] * n[g]
    T = np.concatenate([uvs[g], h[..., None]], axis=-1)
    M = np.swapaxes(X[..., 1:, :] - X[..., :1, :], -1, -2)  # columns A_k − A_0
    D = np.swapaxes(T[..., 1:, :] - T[..., :1, :], -1, -2)
    det = np.linalg.det(M)
    scale = np.abs(M).max(axis=(-1, -2)) ** 3
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    M_inv = np.zeros_like(M)
    M_inv[ok] = np.linalg.inv(M[ok])
    G = D @ M_inv
    return X, M_inv, G, T[..., 0, :], ok


def planar_normals(height: np.ndarray, scale: float) -> np.ndarray:
    """H×W×3 unit normals in the rectangle's local (u, v, w) frame as covectors: (−s ∂h/∂u, −s ∂h/∂v, 1),
    central differences with texel spacing (1/W, 1/H)."""
    h = np.asarray(height, np.float64)
    dh_dv, dh_du = np.gradient(h, 1.0 / h.shape[0], 1.0 / h.shape[1])
    n = np.stack([-scale * dh_du, -scale * dh_dv, np.ones_like(h)], axis=-1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def planar_setup(scale: float, rect_transform: np.ndarray, camera: Camera, n_samples: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What both planar casters (this and the GPU's) start from, after checking the arguments: the rectangle's
    linear part and offset, the camera centre and pixel → direction map in its frame, and the 8 corners of
    its box [0, 1]² × [0, scale] in local coordinates."""
    if n_samples < 2:
        raise ValueError("n_samples must be ≥ 2")
    if not scale > 0:
        raise ValueError("scale must be positive")
    linear, offset = object_frame(rect_transform)
    origin, pixel_to_dir = ray_setup(camera, linear, offset)
    corners = np.array([[u, v, w] for u in (0, 1) for v in (0, 1) for w in (0.0, scale)], dtype=np.float64)
    return linear, offset, origin, pixel_to_dir, corners


def shade(frame: DisplacedFrame, light: np.ndarray, albedo: float | np.ndarray = 1.0) -> np.ndarray:
    """Lambert H×W×3 float32: albedo · max(n · l, 0) with the frame's normals and the unit world direction
    ``light`` toward the light; 0 where empty."""
    ell = np.asarray(light, np.float64).reshape(3)
    ell = ell / np.linalg.norm(ell)
    cos = np.maximum(frame.normal.astype(np.float64) @ ell, 0.0)
    colour = cos[..., None] * np.broadcast_to(np.asarray(albedo, np.float64), (3,))
    colour[~frame.mask] = 0.0
    return colour.astype(np.float32)


PLANAR_NORMALS = 1e-4  # largest |n̂_k − n̂| of a vertex normal off the mean one for a base the planar caster draws


def rectangle_of(dmap: DisplacementMap) -> np.ndarray:
    """The affine 4×4 (u, v, w) → model map of a base that is one rectangle (two triangles) displaced along one
    normal: w is along its unit normal starting at −scale, so the planar algorithm's [0, 1] height times 2·scale
    spans the map's [−s, s]; InputError otherwise (a projective relief of ``strata relief build``: a grid whose
    normals converge on the capture's camera, or one cell of it)."""
    mesh = dmap.base
    if len(mesh.faces) != 2:
        raise InputError("--technique", "planar", f"needs a model whose base is one rectangle (2 triangles), "
                         f"this one has {len(mesh.faces)}; draw it with tetra or software-tetra")
    uv, p = mesh.uvs.astype(np.float64), mesh.positions.astype(np.float64)
    # the affine map through three corners, checked on the fourth
    a = np.column_stack([uv[:3], np.ones(3)])
    coeff = np.linalg.lstsq(a, p[:3], rcond=None)[0]  # rows: ∂/∂u, ∂/∂v, origin
    if np.abs(np.column_stack([uv, np.ones(len(uv))]) @ coeff - p).max() > 1e-5 * np.ptp(p, axis=0).max():
        raise InputError("--technique", "planar", "the base is not a flat parallelogram in its texture coordinates")
    normals = mesh.normals.astype(np.float64)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normal = normals.mean(axis=0)  # the side the displacement goes (not ∂u × ∂v: v runs
    normal /= np.linalg.norm(normal)  # down the image, so that cross product may point the other way)
    off = float(np.linalg.norm(normals - normal, axis=1).max())
    if off > PLANAR_NORMALS:
        angle = np.degrees(2 * np.arcsin(min(off / 2, 1.0)))
        raise InputError("--technique", "planar", f"needs a base displaced along one normal, this one's vertex "
                         f"normals turn up to {angle:.2g}° off their mean (a projective relief); draw it with tetra "
                         "or software-tetra")
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = coeff[0], coeff[1], normal  # w in model units: the caster scales h by 2s
    m[:3, 3] = coeff[2] - normal * dmap.scale
    return m


INTERACTIVE = RaycastOptions(tight=True, variable=True)  # what the renderers draw with: tight volumes, §5.4.3 rates
