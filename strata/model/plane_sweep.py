"""Per-view depth maps by plane sweep inside the visual hull (multi-view stereo bounded by the hull; thesis §7.1.1:
shape from the images' parallax, given an approximate geometry).

**Search range.** The visual hull H contains the object, so along the ray of a reference pixel p the object's
first surface lies at or behind the hull's front depth D_r(p). It is searched over S depths
z_k = D_r(p) − δ + k (Δ + δ) / (S − 1), k = 0..S−1, with Δ = :attr:`SweepConfig.depth` × the hull's bounding-box
diagonal (how far behind the hull a surface may hide) and δ one step (the decimated hull may cut slightly inside).

**Fronto-parallel window.** The W × W window around p (pixel stride σ) is taken on the plane z = z_k of the
reference camera. With x_r = z K_r⁻¹ p̃ and x_j = R_rel x_r + t_rel, the homogeneous pixel in neighbour j is
h_j ∝ A p̃ + b / z, A = K_j R_rel K_r⁻¹, b = K_j t_rel, and the point's depth in j is z_j = z (A p̃)_z + b_z: the
plane-induced homography, one multiply-add per window sample.

**Slanted window** (``slanted``, the default). The window lies instead on the plane through the candidate
z r_p (r_p = K_r⁻¹ p̃) with the normal n of the surface the search starts from (:func:`surface_normals` of its
depth map: the hull's, or a refined surface's in a later round). A window pixel q = p + (du, dv) then meets it at
1/z_q = (1 + du n·c₀/n·r_p + dv n·c₁/n·r_p) / z (c₀, c₁ the first two columns of K_r⁻¹) and maps to
h_j ∝ A q̃ + b / z_q: still one multiply-add more a sample; n = (0, 0, 1) gives the fronto-parallel window.

**From a refined surface** (``surface`` of :func:`sweep_view`, a later round of
:func:`strata.model.depth_fusion.refine_by_stereo`): the search starts at that surface's depth instead of the
hull's, and a neighbour is left out for a candidate lying more than ``behind`` behind the neighbour's refined
surface, in place of the hull's loose bound below.

**Score.** Zero-mean normalized cross-correlation (ZNCC, in [−1, 1], blind to each view's gain and offset) of
the reference window (grey: sRGB luma) against each of the K views nearest in direction (by the angle of their
centres about the object's centre, at least ``min_angle`` apart, so that depth moves pixels); the K scores of a
candidate are aggregated as the mean of the best k (``best``): a view where the point is occluded or the
surface is specular scores low and is left out (Kang, Szeliski & Chai 2001). A window that is flat in the
reference (standard deviation < ``min_contrast``) has no depth: ZNCC says nothing there.

**Visibility from the hull.** The hull gives only a *lower* bound on the object's depth in every view: the
visible surface of neighbour j at pixel q lies in [D_j(q), D_j(q) + Δ] under the same assumption that bounds the
search. So a candidate X that projects into j in front of j's hull (z_j < D_j − τ at every pixel around it,
or off j's silhouette) is outside the hull: it cannot be on the object and is dropped; one behind j's hull by
more than Δ + τ is occluded in j: view j is left out for it. In between, the hull cannot tell, and best-k
aggregation handles it (this is where the earlier per-vertex search, :mod:`strata.model.photo_consistency`,
went wrong: it took hull visibility as exact, so the views that saw into a concavity were excluded).

**Result.** The best candidate, refined by a parabola through its neighbours; its score c (aggregated ZNCC)
and uniqueness c − c₂ (c₂ the best other local maximum of the score along the ray: repeating texture such as
lego's studs gives two peaks and a small uniqueness). A depth is kept when c ≥ ``min_score`` and the uniqueness ≥
``min_uniqueness``.

Matching runs at ``scale`` × the photos' resolution, and at most ``max_side`` pixels along a photo's longer side
(cameras scaled with pixel centres kept: u' = s(u + ½) − ½); memory is the grey images and hull depth maps of all
views at that scale, 8 bytes a pixel a view. The cap keeps large photos to the detail the fusion grid can hold:
lego's 800² photos match at 400², a 16 MP photo at 800² rather than 2000² (6 times the pixels to sweep), and
matching lego at its full resolution did not score higher (docs/architecture.md, issue 12).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange
from scipy import ndimage

from strata.core import fields
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize

MAX_STEPS = 256
MAX_NEIGHBOURS = 32


@dataclass(frozen=True)
class SweepConfig:
    """Search depth behind the hull (fraction of the bounding-box diagonal), candidates per pixel, window side
    and stride (pixels at the matching scale), neighbour views, best-k aggregation, least angle between a
    reference and a neighbour (degrees), matching scale and the matching image's largest side, least reference
    contrast (grey, 0..1), least score and uniqueness for a depth to be kept; ``slanted``: windows on the plane
    of the surface the search starts from (the hull, or a refined surface) instead of fronto-parallel."""

    depth: float = 0.25
    steps: int = 40
    window: int = 5
    stride: int = 1
    neighbours: int = 6
    best: int = 2
    min_angle: float = 3.0
    scale: float = 0.5
    max_side: int = 800
    min_contrast: float = 0.02
    min_score: float = 0.5
    min_uniqueness: float = 0.05
    slanted: bool = True

    def checked(self) -> SweepConfig:
        fields.number(self.depth, "--mvs", "sweep depth", positive=True)
        if not 3 <= self.steps <= MAX_STEPS:
            raise InputError("--mvs", "sweep steps", f"{self.steps} is outside 3..{MAX_STEPS}")
        if self.window < 3 or self.window % 2 == 0:
            raise InputError("--mvs", "sweep window", f"must be odd and ≥ 3, got {self.window}")
        if self.stride < 1:
            raise InputError("--mvs", "sweep stride", f"must be ≥ 1, got {self.stride}")
        if not 1 <= self.neighbours <= MAX_NEIGHBOURS:
            raise InputError("--mvs", "sweep neighbours", f"{self.neighbours} is outside 1..{MAX_NEIGHBOURS}")
        if not 1 <= self.best <= self.neighbours:
            raise InputError("--mvs", "sweep best", f"{self.best} is outside 1..{self.neighbours} (neighbours)")
        if not 0 < self.scale <= 1:
            raise InputError("--mvs", "sweep scale", f"{self.scale} is outside (0, 1]")
        if self.max_side < 16:
            raise InputError("--mvs", "sweep max_side", f"must be ≥ 16 pixels, got {self.max_side}")
        for name in ("min_angle", "min_contrast", "min_score", "min_uniqueness"):
            fields.number(getattr(self, name), "--mvs", name)
        return self


@dataclass(frozen=True, eq=False)
class DepthMap:
    """One view's depth map at the matching scale: ``camera`` (scaled), ``depth`` H×W float32 camera z (NaN
    where none was kept), ``score`` and ``uniqueness`` H×W float32 (NaN where none was searched)."""

    camera: Camera
    depth: np.ndarray
    score: np.ndarray
    uniqueness: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.depth)


def scaled_camera(camera: Camera, scale: float) -> tuple[Camera, int, int]:
    """``camera`` for its image resized by ``scale`` (pixel centres kept: u' = s (u + ½) − ½) and the new size."""
    width = max(1, round(camera.width * scale))
    height = max(1, round(camera.height * scale))
    sx, sy = width / camera.width, height / camera.height
    S = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    return Camera(S @ camera.K, camera.R, camera.t, width, height, camera.name), width, height


def grey_of(photo: np.ndarray, width: int, height: int) -> np.ndarray:
    """sRGB photo (H, W, 3) uint8 or float in 0..1 → luma float32 at (height, width), area-averaged."""
    image = np.asarray(photo)
    if image.ndim != 3 or image.shape[2] < 3:
        raise InputError("photos", "image", f"expected an (H, W, 3) colour image, got shape {image.shape}")
    rgb = image[..., :3].astype(np.float32)
    if image.dtype == np.uint8:
        rgb /= 255.0
    grey = rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    if grey.shape != (height, width):
        grey = cv2.resize(grey, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(grey, dtype=np.float32)


def stacked(images: Sequence[np.ndarray], fill: float | bool, dtype=np.float32) -> tuple[np.ndarray, np.ndarray]:
    """Images of possibly different sizes as one (n, H_max, W_max) array padded with ``fill``, and each one's
    (width, height)."""
    hmax = max(im.shape[0] for im in images)
    wmax = max(im.shape[1] for im in images)
    out = np.full((len(images), hmax, wmax), fill, dtype=dtype)
    for r, im in enumerate(images):
        out[r, :im.shape[0], :im.shape[1]] = im
    return out, np.array([[im.shape[1], im.shape[0]] for im in images], dtype=np.int64)


def neighbour_views(cameras: Sequence[Camera], centre: np.ndarray, count: int, min_angle: float) -> np.ndarray:
    """Per view, the ``count`` views nearest in direction about ``centre`` (−1 padded), at least ``min_angle``
    degrees away."""
    d = np.array([c.centre - centre for c in cameras])
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    angle = np.degrees(np.arccos(np.clip(d @ d.T, -1.0, 1.0)))
    angle[angle < min_angle] = np.inf
    np.fill_diagonal(angle, np.inf)
    order = np.argsort(angle, axis=1, kind="stable")[:, :count]
    return np.where(np.isfinite(np.take_along_axis(angle, order, axis=1)), order, -1).astype(np.int64)


@njit(cache=True, inline="always")
def bilinear_inside(image: np.ndarray, x: float, y: float) -> float:
    """The bilinear sample of a 2-D image at pixel coordinates (x, y) (pixel centres at integers), NaN outside
    [0, w − 1] × [0, h − 1]: for photo-consistency scores, where a point off the image must not count."""
    h, w = image.shape
    if not (x >= 0.0 and y >= 0.0 and x <= w - 1.0 and y <= h - 1.0):
        return np.nan
    x0 = min(int(x), w - 2)
    y0 = min(int(y), h - 2)
    fx, fy = x - x0, y - y0
    top = image[y0, x0] * (1.0 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1.0 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1.0 - fy) + bottom * fy


@njit(cache=True, parallel=True)
def _sweep(pixels, tilt, Kinv, ref, ref_depth, images, depths, seen, behind, A, b, delta, steps, radius, stride, best,
           min_contrast, tol, out_depth, out_score, out_unique):
    """Best depth, score and uniqueness of each reference pixel (u, v) in ``pixels``, searched from
    ``ref_depth``; NaN where none. ``tilt``: each pixel's window plane normal (reference camera frame; (0, 0, 1)
    is fronto-parallel), ``Kinv`` the reference's K⁻¹. ``depths``: the neighbours' hull depths (outside test),
    ``seen``: the surface deciding occlusion, ``behind``: how far behind it a point still counts as seen."""
    n = pixels.shape[0]
    K = images.shape[0]
    side = 2 * radius + 1
    m = side * side
    H, W = ref.shape
    for idx in prange(n):
        u = pixels[idx, 0]
        v = pixels[idx, 1]
        out_depth[idx] = np.nan
        out_score[idx] = np.nan
        out_unique[idx] = np.nan
        if u - radius * stride < 0 or v - radius * stride < 0 or u + radius * stride >= W or \
                v + radius * stride >= H:
            continue
        a = np.empty(m)
        mean = 0.0
        for i in range(side):
            for j in range(side):
                val = ref[v + (i - radius) * stride, u + (j - radius) * stride]
                a[i * side + j] = val
                mean += val
        mean /= m
        var = 0.0
        for t in range(m):
            a[t] -= mean
            var += a[t] * a[t]
        if var < m * min_contrast * min_contrast:
            continue
        norm = math.sqrt(var)
        for t in range(m):
            a[t] /= norm
        z0 = ref_depth[v, u] - delta / (steps - 1)
        step = (delta + delta / (steps - 1)) / (steps - 1)
        # The window's plane n·X = n·(z r_p): a window pixel p + (du, dv) has 1/z_q = (n·r_p + du n·c0 + dv n·c1)
        # / (z n·r_p), c0, c1 the first columns of K⁻¹ (r_p = K⁻¹ p̃, so fronto-parallel gives 1/z_q = 1/z).
        n_p = tilt[idx, 0] * (Kinv[0, 0] * u + Kinv[0, 1] * v + Kinv[0, 2]) + \
            tilt[idx, 1] * (Kinv[1, 0] * u + Kinv[1, 1] * v + Kinv[1, 2]) + \
            tilt[idx, 2] * (Kinv[2, 0] * u + Kinv[2, 1] * v + Kinv[2, 2])
        n_u = (tilt[idx, 0] * Kinv[0, 0] + tilt[idx, 1] * Kinv[1, 0] + tilt[idx, 2] * Kinv[2, 0]) / n_p
        n_v = (tilt[idx, 0] * Kinv[0, 1] + tilt[idx, 1] * Kinv[1, 1] + tilt[idx, 2] * Kinv[2, 1]) / n_p
        scores = np.full(steps, -np.inf)
        nccs = np.empty(K)
        for k in range(steps):
            z = z0 + k * step
            if z <= 0.0:
                continue
            outside = False
            count = 0
            for jv in range(K):
                Hj, Wj = images[jv].shape
                ax = A[jv, 0, 0] * u + A[jv, 0, 1] * v + A[jv, 0, 2]
                ay = A[jv, 1, 0] * u + A[jv, 1, 1] * v + A[jv, 1, 2]
                az = A[jv, 2, 0] * u + A[jv, 2, 1] * v + A[jv, 2, 2]
                cx = ax + b[jv, 0] / z
                cy = ay + b[jv, 1] / z
                cz = az + b[jv, 2] / z
                if cz <= 0.0:
                    continue
                x = cx / cz
                y = cy / cz
                if not (x >= 0.0 and y >= 0.0 and x <= Wj - 1.0 and y <= Hj - 1.0):
                    continue
                zj = z * cz
                x0 = min(int(x), Wj - 2)
                y0 = min(int(y), Hj - 2)
                dmin = np.inf
                for dy in range(2):
                    for dx in range(2):
                        dval = depths[jv, y0 + dy, x0 + dx]
                        if dval < dmin:
                            dmin = dval
                if dmin == np.inf or zj < dmin - tol:
                    outside = True  # off view j's silhouette, or in front of its hull: outside the hull
                    break
                near = seen[jv, min(int(y + 0.5), Hj - 1), min(int(x + 0.5), Wj - 1)]
                if zj > near + behind + tol:
                    continue  # behind the seen surface (the hull: by more than the search depth): occluded in j
                # The window on the plane z, sampled in view j.
                sb = 0.0
                sbb = 0.0
                sab = 0.0
                ok = True
                for i in range(side):
                    dv = (i - radius) * stride
                    for j in range(side):
                        du = (j - radius) * stride
                        inv_zq = (1.0 + du * n_u + dv * n_v) / z
                        if inv_zq <= 0.0:
                            ok = False
                            break
                        hx = ax + du * A[jv, 0, 0] + dv * A[jv, 0, 1] + b[jv, 0] * inv_zq
                        hy = ay + du * A[jv, 1, 0] + dv * A[jv, 1, 1] + b[jv, 1] * inv_zq
                        hz = az + du * A[jv, 2, 0] + dv * A[jv, 2, 1] + b[jv, 2] * inv_zq
                        if hz <= 0.0:
                            ok = False
                            break
                        val = bilinear_inside(images[jv], hx / hz, hy / hz)
                        if not (val == val):
                            ok = False
                            break
                        sb += val
                        sbb += val * val
                        sab += a[i * side + j] * val
                    if not ok:
                        break
                if not ok:
                    continue
                vb = sbb - sb * sb / m
                nccs[count] = sab / math.sqrt(vb) if vb > 1e-12 else 0.0
                count += 1
            if outside or count < best:
                continue
            # The mean of the best ``best`` scores (partial selection, K is small).
            total = 0.0
            for r in range(best):
                top = r
                for q in range(r + 1, count):
                    if nccs[q] > nccs[top]:
                        top = q
                tmp = nccs[r]
                nccs[r] = nccs[top]
                nccs[top] = tmp
                total += nccs[r]
            scores[k] = total / best
        kb = 0
        for k in range(1, steps):
            if scores[k] > scores[kb]:
                kb = k
        if scores[kb] == -np.inf:
            continue
        # The second peak: the best other local maximum (a broad main peak has none on its shoulders).
        second = -1.0
        for k in range(steps):
            if k == kb or scores[k] <= second:
                continue
            if (k == 0 or scores[k] >= scores[k - 1]) and (k == steps - 1 or scores[k] >= scores[k + 1]):
                second = scores[k]
        offset = 0.0
        if 0 < kb < steps - 1 and scores[kb - 1] > -np.inf and scores[kb + 1] > -np.inf:
            curvature = scores[kb - 1] - 2.0 * scores[kb] + scores[kb + 1]
            if curvature < 0.0:
                offset = 0.5 * (scores[kb - 1] - scores[kb + 1]) / curvature
        out_depth[idx] = z0 + (kb + offset) * step
        out_score[idx] = scores[kb]
        out_unique[idx] = scores[kb] - second


def surface_normals(depth: np.ndarray, camera: Camera, max_tilt: float = 70.0, smooth: float = 1.0) -> np.ndarray:
    """Unit normals (H, W, 3, camera frame) of the surface a depth map (+inf or NaN where none) sees: the cross
    product of its back-projection's central differences, Gaussian-smoothed (``smooth`` pixels). Where a
    neighbour has no depth or the depth jumps (an occluding edge), or the normal is tilted more than
    ``max_tilt`` degrees from the viewing ray, the normal is fronto-parallel, (0, 0, 1)."""
    H, W = depth.shape
    valid = np.isfinite(depth)
    z = np.where(valid, depth, 0.0).astype(np.float64)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    Kinv = np.linalg.inv(camera.K)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ Kinv.T
    X = rays * z[..., None]
    if smooth > 0:
        weight = ndimage.gaussian_filter(valid.astype(np.float64), smooth)
        X = np.stack([ndimage.gaussian_filter(X[..., c], smooth) for c in range(3)], axis=-1) / \
            np.maximum(weight, 1e-12)[..., None]
    du = np.zeros_like(X)
    dv = np.zeros_like(X)
    du[:, 1:-1] = X[:, 2:] - X[:, :-2]
    dv[1:-1] = X[2:] - X[:-2]
    n = np.cross(du, dv)
    length = np.linalg.norm(n, axis=-1)
    n /= np.maximum(length, 1e-300)[..., None]
    ray = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    cos = np.abs(np.sum(n * ray, axis=-1))
    inner = ndimage.binary_erosion(valid, iterations=2 + math.ceil(2 * smooth))
    jump = np.zeros_like(valid)
    jump[1:-1, 1:-1] = (np.abs(z[1:-1, 2:] - z[1:-1, :-2]) + np.abs(z[2:, 1:-1] - z[:-2, 1:-1])) > 0.05 * z[1:-1, 1:-1]
    jump = ndimage.binary_dilation(jump, iterations=2)
    good = inner & ~jump & (length > 0) & (cos >= math.cos(math.radians(max_tilt)))
    out = np.zeros((H, W, 3))
    out[..., 2] = 1.0
    out[good] = n[good]
    return out


def _relative(ref: Camera, other: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) with neighbour pixel h ∝ A p̃ + b / z for reference pixel p at reference depth z."""
    R = other.R @ ref.R.T
    t = other.t - R @ ref.t
    return other.K @ R @ np.linalg.inv(ref.K), other.K @ t


def sweep_view(reference: int, neighbours: Sequence[int], cameras: Sequence[Camera], grey: Sequence[np.ndarray],
               hull_depth: Sequence[np.ndarray], delta: float, config: SweepConfig,
               pixels: np.ndarray | None = None, surface: Sequence[np.ndarray] | None = None,
               behind: float = 0.0) -> DepthMap:
    """The depth map of view ``reference`` against ``neighbours``, all at the matching scale already
    (``cameras`` scaled, ``grey`` images and ``hull_depth`` maps of that size; +inf off the hull). ``pixels``
    (n, 2) (u, v): where to search (default: every pixel on the hull, or on ``surface``).

    ``surface``: depth maps of a refined surface inside the hull, one per view; the search then starts at the
    reference's surface and a neighbour sees a candidate only if it lies at most ``behind`` (world units)
    behind the neighbour's surface. Without it, the hull bounds both (a neighbour is occluded only beyond the
    search depth behind its hull)."""
    ref = cameras[reference]
    H, W = ref.height, ref.width
    neighbours = [int(j) for j in neighbours if j >= 0]
    depth = np.full((H, W), np.nan, dtype=np.float32)
    score = np.full((H, W), np.nan, dtype=np.float32)
    unique = np.full((H, W), np.nan, dtype=np.float32)
    if len(neighbours) < config.best:
        return DepthMap(ref, depth, score, unique)
    start = hull_depth if surface is None else surface
    if pixels is None:
        v, u = np.nonzero(np.isfinite(start[reference]))
        pixels = np.stack([u, v], axis=1)
    pixels = np.ascontiguousarray(pixels, dtype=np.int64)
    images, _ = stacked([grey[j] for j in neighbours], 0.0)
    depths, _ = stacked([hull_depth[j] for j in neighbours], np.inf)  # padding is off every silhouette
    seen = depths if surface is None else stacked([surface[j] for j in neighbours], np.inf)[0]
    rel = [_relative(ref, cameras[j]) for j in neighbours]
    A = np.ascontiguousarray(np.stack([r[0] for r in rel]))
    b = np.ascontiguousarray(np.stack([r[1] for r in rel]))
    out = np.empty((3, len(pixels)))
    tol = 2.0 * delta / (config.steps - 1)
    if config.slanted:
        tilt = np.ascontiguousarray(surface_normals(start[reference], ref)[pixels[:, 1], pixels[:, 0]],
                                    dtype=np.float64)
    else:
        tilt = np.tile(np.array([0.0, 0.0, 1.0]), (len(pixels), 1))
    _sweep(pixels, tilt, np.linalg.inv(ref.K), np.ascontiguousarray(grey[reference], dtype=np.float32),
           np.ascontiguousarray(start[reference], dtype=np.float32), images, depths, seen,
           float(delta if surface is None else behind), A, b, float(delta), int(config.steps), config.window // 2,
           int(config.stride), int(config.best), float(config.min_contrast), float(tol), out[0], out[1], out[2])
    score[pixels[:, 1], pixels[:, 0]] = out[1]
    unique[pixels[:, 1], pixels[:, 0]] = out[2]
    keep = np.isfinite(out[0]) & (out[1] >= config.min_score) & (out[2] >= config.min_uniqueness)
    depth[pixels[keep, 1], pixels[keep, 0]] = out[0, keep]
    return DepthMap(ref, depth, score, unique)


@dataclass(frozen=True, eq=False)
class SweepInputs:
    """Everything the sweep reads, at the matching scale: scaled cameras, grey images, hull depth maps,
    neighbours per view, the search depth Δ (world units)."""

    cameras: list[Camera]
    grey: list[np.ndarray]
    hull_depth: list[np.ndarray]
    neighbours: np.ndarray
    delta: float


def prepare(cameras: Sequence[Camera], photos: Callable[[int], np.ndarray], hull: TriangleMesh,
            config: SweepConfig) -> SweepInputs:
    """Scale the cameras, load every photo in grey and rasterize the hull's depth in every view."""
    config = config.checked()
    if len(cameras) < 2:
        raise InputError("photos", "views", f"multi-view stereo needs at least 2 views, got {len(cameras)}")
    if len(hull.faces) == 0:
        raise InputError("hull", "mesh", "the hull has no faces")
    lo, hi = hull.bounds()
    diagonal = float(np.linalg.norm(hi - lo))
    scaled, grey, hull_depth = [], [], []
    for i, camera in enumerate(cameras):
        photo = np.asarray(photos(i))
        if photo.shape[:2] != (camera.height, camera.width):
            raise InputError(camera.name or "photos", "image", f"is {photo.shape[1]}×{photo.shape[0]}, camera "
                             f"says {camera.width}×{camera.height}")
        cam, w, h = scaled_camera(camera, min(config.scale, config.max_side / max(camera.width, camera.height)))
        scaled.append(cam)
        grey.append(grey_of(photo, w, h))
        hull_depth.append(rasterize(hull.positions, hull.faces, cam).depth)
    neighbours = neighbour_views(cameras, (lo + hi) / 2, config.neighbours, config.min_angle)
    return SweepInputs(scaled, grey, hull_depth, neighbours, config.depth * diagonal)


def sweep_depths(cameras: Sequence[Camera], photos: Callable[[int], np.ndarray], hull: TriangleMesh,
                 config: SweepConfig = SweepConfig(), progress: Callable[[], object] | None = None,
                 inputs: SweepInputs | None = None, surface: Sequence[np.ndarray] | None = None,
                 behind: float = 0.0) -> tuple[list[DepthMap], SweepInputs]:
    """A depth map per view (:func:`sweep_view` against its nearest views, from a refined ``surface``'s depth
    maps if given), and the inputs it was made from."""
    if inputs is None:
        inputs = prepare(cameras, photos, hull, config)
    config = config.checked()
    maps = []
    for i in range(len(inputs.cameras)):
        maps.append(sweep_view(i, inputs.neighbours[i], inputs.cameras, inputs.grey, inputs.hull_depth,
                               inputs.delta, config, surface=surface, behind=behind))
        if progress is not None:
            progress()
    return maps, inputs
