"""Visual hull by marching intersections (thesis §3.2.2; Tarini et al., VMV 2002; Rocchini et al., SMI 2001).

The hull ⋂_v S_v of the silhouette cones is sampled by three families of axis-parallel rays, one N×N grid of
rays per axis over the bounding box. Each ray keeps a sorted list of disjoint half-open intervals
[s_in, s_out) of its parameter s (the world coordinate along its axis) that are still inside every cone seen
so far. Memory is O(N² · intervals per ray): no N³ array is ever made.

Carving by one view. With P = K[R|t], the points of the ray X(s) = A + s·e_a project to homogeneous pixels
h(s) = P(A,1) + s·P(e_a,0), so the pixel u(s) = h_xy(s)/h_z(s) is a projective function of s and every
pixel-boundary crossing u_x = m + ½ (or u_y = m + ½) has the closed form s = ((m+½)h0_z − h0_x)/(hd_x −
(m+½)hd_z). Walking the silhouette along the ray's image with these crossings is an exact DDA (no
Bresenham rounding): each background↔object transition is back-projected to its exact ray parameter.
A view constrains only the part of a ray inside its frustum (in front of the camera and on the image);
the rest is left unconstrained, so objects that leave the frame in some views keep their shape.

The thesis's cache. All rays of family a seen from camera centre C lie in planes of the pencil through the
axis line (C, e_a); rays in the same plane project to the same image line. Writing the in-plane direction
u⊥(φ) = cos φ e_b + sin φ e_c, a point of that half-plane is X(κ) = C + ρ(u⊥ + κ e_a), whose projection
h(κ) = KR u⊥ + κ KR e_a does not depend on ρ. So one walk of the half-plane's image line in κ serves every
ray at angle φ: a ray at distance ρ from the axis, passing through C_a along e_a, has s = C_a + ρκ. Rays are
grouped by φ into bins narrow enough that the image lines of one bin stay within ``line_tolerance`` pixels
of each other (a rotation dφ moves an image point by at most f·dφ/cos α, α the angle off the optical axis),
and the walk is done once per bin. ``line_tolerance = 0`` walks every ray on its own line (exact mode).

Both modes reduce to the same kernel: a line is (h0, hd, κ range); a ray maps κ to s = offset + scale·κ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

from strata.core.camera import Camera

# Rays whose 2D line passes this close to the camera axis (in units of the grid spacing) are walked
# individually: their angle φ is ill-conditioned, and there are few of them.
NEAR_AXIS_CELLS = 1.0
# Depth below which a point counts as behind the camera (camera units, relative to the box size).
NEAR_DEPTH_FRACTION = 1e-9


@dataclass(frozen=True)
class Grid:
    """N samples per axis over the box [lo, hi]: sample i of axis a is at lo[a] + i·h[a]."""

    lo: np.ndarray
    hi: np.ndarray
    n: int

    @property
    def spacing(self) -> np.ndarray:
        return (self.hi - self.lo) / (self.n - 1)

    def coords(self, axis: int) -> np.ndarray:
        return self.lo[axis] + np.arange(self.n) * self.spacing[axis]


def other_axes(axis: int) -> tuple[int, int]:
    """The two axes (b, c) spanning a family's cross-section, cyclic so that e_b × e_c = e_a."""
    return (axis + 1) % 3, (axis + 2) % 3


@dataclass
class RayFamily:
    """Rays parallel to ``axis``: ray r = j·N + k sits at (b, c) = grid coords (j, k) of the other axes.

    Intervals are stored compressed: ray r owns ``bounds[offsets[r]:offsets[r+1]]`` (rows [s_in, s_out)).
    """

    axis: int
    offsets: np.ndarray  # (N²+1,) int64
    bounds: np.ndarray  # (total, 2) float64

    @property
    def interval_count(self) -> int:
        return len(self.bounds)

    @property
    def nbytes(self) -> int:
        return self.offsets.nbytes + self.bounds.nbytes


@dataclass
class MIHull:
    """The marching-intersections representation of a visual hull: three ray families over one grid."""

    grid: Grid
    families: list[RayFamily]
    lines_walked: int = 0
    rays_carved: int = 0

    @property
    def nbytes(self) -> int:
        return sum(f.nbytes for f in self.families)

    @property
    def is_empty(self) -> bool:
        return all(f.interval_count == 0 for f in self.families)


def initial_hull(grid: Grid) -> MIHull:
    """Every ray fully inside the box: one interval [lo_a, hi_a + h_a/2) each (so s = hi_a is inside)."""
    n2 = grid.n * grid.n
    families = []
    for a in range(3):
        bounds = np.empty((n2, 2))
        bounds[:, 0] = grid.lo[a]
        bounds[:, 1] = grid.hi[a] + 0.5 * grid.spacing[a]
        families.append(RayFamily(a, np.arange(n2 + 1, dtype=np.int64), bounds))
    return MIHull(grid, families)


# ---------------------------------------------------------------------------------------------------------
# The walk of one image line through the silhouette.


@njit(cache=True, inline="always")
def _crossing(b: float, h0a: float, h0z: float, hda: float, hdz: float) -> float:
    """κ at which the pixel coordinate (h0a + κ hda)/(h0z + κ hdz) equals b."""
    den = hda - b * hdz
    if den == 0.0:
        return math.inf
    return (b * h0z - h0a) / den


@njit(cache=True)
def _frustum_range(h0, hd, k0, k1, width, height, zmin):
    """Sub-range of [k0, k1] where the line is in front of the camera and on the image (may be empty)."""
    lo, hi = k0, k1
    # depth: h0z + κ hdz > zmin
    if hd[2] > 0.0:
        lo = max(lo, (zmin - h0[2]) / hd[2])
    elif hd[2] < 0.0:
        hi = min(hi, (zmin - h0[2]) / hd[2])
    elif h0[2] <= zmin:
        return 1.0, 0.0
    # image borders, multiplied through by the positive depth: -½ ≤ u < W-½ is linear in κ.
    for axis in range(2):
        limit_lo = -0.5
        limit_hi = (width if axis == 0 else height) - 0.5
        for limit, sign in ((limit_lo, 1.0), (limit_hi, -1.0)):
            # sign·(h0a + κ hda − limit (h0z + κ hdz)) ≥ 0
            c0 = sign * (h0[axis] - limit * h0[2])
            c1 = sign * (hd[axis] - limit * hd[2])
            if c1 > 0.0:
                lo = max(lo, -c0 / c1)
            elif c1 < 0.0:
                hi = min(hi, -c0 / c1)
            elif c0 < 0.0:
                return 1.0, 0.0
    return lo, hi


@njit(cache=True)
def _walk_line(h0, hd, k0, k1, mask, dist, zmin, out, cap):
    """Inside intervals of [k0, k1] along one line: outside the frustum, or on silhouette pixels.

    ``dist`` is the chessboard distance from each pixel to the nearest pixel of the other value: from a
    pixel p with dist D ≥ 2 the line may jump to where it is D − 1 pixels from p (in the max norm), since
    every pixel it passes on the way has p's value. Near the silhouette (D = 1) it steps pixel by pixel
    with exact crossings. Returns the number of intervals and writes the first ``cap`` of them to ``out``.
    """
    height, width = mask.shape
    count = 0
    f0, f1 = _frustum_range(h0, hd, k0, k1, width, height, zmin)
    if f0 >= f1:
        if cap > 0:
            out[0, 0] = k0
            out[0, 1] = k1
        return 1
    # Unconstrained stretch before the frustum.
    run_start = k0
    open_run = f0 > k0
    # Start pixel: evaluate just inside the range so a start on a pixel boundary is unambiguous.
    km = f0 + 1e-9 * (f1 - f0)
    hz = h0[2] + km * hd[2]
    ux = (h0[0] + km * hd[0]) / hz
    uy = (h0[1] + km * hd[1]) / hz
    px = min(max(math.floor(ux + 0.5), 0), width - 1)
    py = min(max(math.floor(uy + 0.5), 0), height - 1)
    sx = hd[0] * h0[2] - h0[0] * hd[2]  # sign of du_x/dκ (constant along the line)
    sy = hd[1] * h0[2] - h0[1] * hd[2]
    stepx = 1 if sx > 0 else (-1 if sx < 0 else 0)
    stepy = 1 if sy > 0 else (-1 if sy < 0 else 0)
    inside = mask[py, px]
    if inside and not open_run:
        run_start = f0
        open_run = True
    elif not inside and open_run:
        if count < cap:
            out[count, 0] = run_start
            out[count, 1] = f0
        count += 1
        open_run = False
    kappa = f0
    for _ in range(width + height + 2):
        d = dist[py, px]
        if d >= 2:
            kj = math.inf
            if stepx != 0:
                t = _crossing(px + stepx * (d - 1), h0[0], h0[2], hd[0], hd[2])
                if t > kappa:
                    kj = t
            if stepy != 0:
                t = _crossing(py + stepy * (d - 1), h0[1], h0[2], hd[1], hd[2])
                if kappa < t < kj:
                    kj = t
            if kj >= f1:
                break
            hz = h0[2] + kj * hd[2]
            px = math.floor((h0[0] + kj * hd[0]) / hz + 0.5)
            py = math.floor((h0[1] + kj * hd[1]) / hz + 0.5)
            kappa = kj
            if px < 0 or px >= width or py < 0 or py >= height:
                break
            continue
        kx = _crossing(px + 0.5 * stepx, h0[0], h0[2], hd[0], hd[2]) if stepx != 0 else math.inf
        ky = _crossing(py + 0.5 * stepy, h0[1], h0[2], hd[1], hd[2]) if stepy != 0 else math.inf
        # A root behind the current κ lies on the other branch of the projective map (the line tends to
        # its vanishing point without reaching that pixel boundary): no crossing ahead.
        if kx < kappa:
            kx = math.inf
        if ky < kappa:
            ky = math.inf
        if kx <= ky:
            kappa = kx
            px += stepx
        else:
            kappa = ky
            py += stepy
        if kappa >= f1 or px < 0 or px >= width or py < 0 or py >= height:
            break
        state = mask[py, px]
        if state != inside:
            inside = state
            if state:
                run_start = kappa
                open_run = True
            else:
                if count < cap:
                    out[count, 0] = run_start
                    out[count, 1] = kappa
                count += 1
                open_run = False
    # Unconstrained stretch after the frustum joins any run still open at its end.
    if f1 < k1:
        if not open_run:
            run_start = f1
            open_run = True
        if count < cap:
            out[count, 0] = run_start
            out[count, 1] = k1
        count += 1
    elif open_run:
        if count < cap:
            out[count, 0] = run_start
            out[count, 1] = f1
        count += 1
    return count


# Intervals a line's walk keeps in place; lines with more are walked again into an exact-size buffer.
LINE_CAPACITY = 8


@njit(cache=True, parallel=True)
def _walk_lines(h0s, hds, kranges, mask, dist, zmin):
    """Walk every line (parallel): compressed inside intervals in κ per line."""
    n_lines = len(h0s)
    counts = np.zeros(n_lines + 1, dtype=np.int64)
    buffer = np.empty((n_lines, LINE_CAPACITY, 2))
    for li in prange(n_lines):
        counts[li + 1] = _walk_line(h0s[li], hds[li], kranges[li, 0], kranges[li, 1], mask, dist, zmin,
                                    buffer[li], LINE_CAPACITY)
    offsets = np.cumsum(counts)
    out = np.empty((offsets[-1], 2))
    for li in prange(n_lines):
        c = offsets[li + 1] - offsets[li]
        if c <= LINE_CAPACITY:
            out[offsets[li]:offsets[li + 1]] = buffer[li, :c]
        else:
            _walk_line(h0s[li], hds[li], kranges[li, 0], kranges[li, 1], mask, dist, zmin, out[offsets[li]:], c)
    return offsets, out


# ---------------------------------------------------------------------------------------------------------
# Intersecting each ray's intervals with its line's intervals.


@njit(cache=True, inline="always")
def _intersect(a, a0, a1, b, b0, b1, off, scale, out, o, write):
    """Two-pointer intersection of a[a0:a1] with (off + scale·b[b0:b1]); returns intervals written."""
    i, j, count = a0, b0, 0
    while i < a1 and j < b1:
        lo = max(a[i, 0], off + scale * b[j, 0])
        hi = min(a[i, 1], off + scale * b[j, 1])
        if lo < hi:
            if write:
                out[o + count, 0] = lo
                out[o + count, 1] = hi
            count += 1
        if a[i, 1] < off + scale * b[j, 1]:
            i += 1
        else:
            j += 1
    return count


@njit(cache=True, parallel=True)
def _intersect_rays(offsets, bounds, ray_ids, ray_line, ray_off, ray_scale, line_offsets, line_bounds):
    n_rays = len(offsets) - 1
    counts = np.zeros(n_rays + 1, dtype=np.int64)
    for q in prange(len(ray_ids)):
        r = ray_ids[q]
        li = ray_line[q]
        counts[r + 1] = _intersect(bounds, offsets[r], offsets[r + 1], line_bounds, line_offsets[li],
                                   line_offsets[li + 1], ray_off[q], ray_scale[q], bounds, 0, False)
    new_offsets = np.cumsum(counts)
    new_bounds = np.empty((new_offsets[-1], 2))
    for q in prange(len(ray_ids)):
        r = ray_ids[q]
        li = ray_line[q]
        _intersect(bounds, offsets[r], offsets[r + 1], line_bounds, line_offsets[li], line_offsets[li + 1],
                   ray_off[q], ray_scale[q], new_bounds, new_offsets[r], True)
    return new_offsets, new_bounds


# ---------------------------------------------------------------------------------------------------------
# Building the lines of one view for one family.


@njit(cache=True, parallel=True)
def _ray_lines(offsets, bounds, n, a, b, c, lo, h, C, M, P, dphi, near_rho):
    """Lines of one view for one family, and for each live ray its line and κ → s map.

    A ray at (b, c) = (pb, pc) has angle φ and distance ρ about the camera axis line (C, e_a) in the
    cross-section; rays in one φ bin of width ``dphi`` share the line of the bin's central half-plane, with
    s = C_a + ρκ. Rays with ρ < ``near_rho`` (and every ray when ``dphi`` ≤ 0) walk their own line, κ = s.
    """
    ray_ids = np.flatnonzero(offsets[1:] > offsets[:-1])
    live = len(ray_ids)
    ray_bin = np.full(live, -1, dtype=np.int64)
    off = np.zeros(live)
    scale = np.ones(live)
    k_lo = np.empty(live)
    k_hi = np.empty(live)
    pbs = np.empty(live)
    pcs = np.empty(live)
    n_bins = math.ceil(2 * math.pi / dphi) + 1 if dphi > 0 else 0
    for q in prange(live):
        r = ray_ids[q]
        pb = lo[b] + (r // n) * h[b]
        pc = lo[c] + (r % n) * h[c]
        s_lo, s_hi = bounds[offsets[r], 0], bounds[offsets[r + 1] - 1, 1]
        pbs[q], pcs[q] = pb, pc
        rho = math.hypot(pb - C[b], pc - C[c])
        if n_bins > 0 and rho >= near_rho:
            phi = math.atan2(pc - C[c], pb - C[b])
            ray_bin[q] = min(int((phi + math.pi) / dphi), n_bins - 1)
            off[q], scale[q] = C[a], rho
            k_lo[q], k_hi[q] = (s_lo - C[a]) / rho, (s_hi - C[a]) / rho
        else:
            k_lo[q], k_hi[q] = s_lo, s_hi
    # Number the occupied bins, then give every own-line ray a line after them.
    bin_line = np.full(max(n_bins, 1), -1, dtype=np.int64)
    n_lines = 0
    for q in range(live):
        if ray_bin[q] >= 0 and bin_line[ray_bin[q]] < 0:
            bin_line[ray_bin[q]] = n_lines
            n_lines += 1
    n_shared = n_lines
    for q in range(live):
        if ray_bin[q] < 0:
            n_lines += 1
    ray_line = np.empty(live, dtype=np.int64)
    h0 = np.empty((n_lines, 3))
    hd = np.empty((n_lines, 3))
    kr = np.empty((n_lines, 2))
    kr[:, 0] = np.inf
    kr[:, 1] = -np.inf
    own = n_shared
    for q in range(live):
        if ray_bin[q] >= 0:
            li = bin_line[ray_bin[q]]
            if kr[li, 0] == np.inf:  # first ray of this bin: the bin's central half-plane
                phi_c = (ray_bin[q] + 0.5) * dphi - math.pi
                cb, sc = math.cos(phi_c), math.sin(phi_c)
                for d in range(3):
                    h0[li, d] = M[d, b] * cb + M[d, c] * sc
                    hd[li, d] = M[d, a]
        else:
            li = own
            own += 1
            for d in range(3):
                h0[li, d] = P[d, b] * pbs[q] + P[d, c] * pcs[q] + P[d, 3]
                hd[li, d] = P[d, a]
        ray_line[q] = li
        kr[li, 0] = min(kr[li, 0], k_lo[q])
        kr[li, 1] = max(kr[li, 1], k_hi[q])
    return ray_ids, ray_line, off, scale, h0, hd, kr


def _angle_step(camera: Camera, line_tolerance: float) -> float:
    """Bin width dφ keeping one bin's image lines within ``line_tolerance`` pixels (0: no bins).

    Turning a half-plane about the camera axis line by dφ moves the image of its points by at most
    f·dφ/cos α, α the largest angle off the optical axis inside the image.
    """
    if line_tolerance <= 0:
        return 0.0
    fx, fy = camera.K[0, 0], camera.K[1, 1]
    half_diag = math.hypot(camera.width, camera.height) / 2
    return line_tolerance * math.cos(math.atan(half_diag / min(fx, fy))) / max(fx, fy)


def carve_view(hull: MIHull, camera: Camera, mask: np.ndarray, line_tolerance: float) -> None:
    """Intersect every ray of ``hull`` with the silhouette cone of one view (in place)."""
    zmin = NEAR_DEPTH_FRACTION * float(np.linalg.norm(hull.grid.hi - hull.grid.lo))
    mask = np.ascontiguousarray(mask, dtype=np.bool_)
    as_u8 = mask.view(np.uint8)
    # Exact chessboard distances; a uniform mask has none (infinite), and no jump needs more than W + H.
    dist = np.where(mask, cv2.distanceTransform(as_u8, cv2.DIST_C, 3), cv2.distanceTransform(1 - as_u8, cv2.DIST_C, 3))
    dist = np.minimum(dist, mask.shape[0] + mask.shape[1]).astype(np.int32)
    grid = hull.grid
    lo, h = grid.lo.astype(np.float64), grid.spacing.astype(np.float64)
    dphi = _angle_step(camera, line_tolerance)
    M = camera.K @ camera.R
    for family in hull.families:
        a = family.axis
        b, c = other_axes(a)
        near_rho = NEAR_AXIS_CELLS * min(h[b], h[c])
        ray_ids, ray_line, off, scale, h0, hd, kr = _ray_lines(
            family.offsets, family.bounds, grid.n, a, b, c, lo, h, camera.centre, M, camera.P, dphi, near_rho)
        if len(ray_ids) == 0:
            continue
        line_offsets, line_bounds = _walk_lines(h0, hd, kr, mask, dist, zmin)
        family.offsets, family.bounds = _intersect_rays(family.offsets, family.bounds, ray_ids, ray_line, off,
                                                        scale, line_offsets, line_bounds)
        hull.lines_walked += len(h0)
        hull.rays_carved += len(ray_ids)


def carve(grid: Grid, cameras: list[Camera], masks, line_tolerance: float = 0.1, progress=None) -> MIHull:
    """The marching-intersections visual hull of the given silhouettes over ``grid``.

    ``masks`` is a sequence (or a callable i → mask) of boolean H×W silhouettes; ``progress`` an optional
    callable invoked after each view.
    """
    hull = initial_hull(grid)
    for i, cam in enumerate(cameras):
        mask = masks(i) if callable(masks) else masks[i]
        carve_view(hull, cam, mask, line_tolerance)
        if progress is not None:
            progress()
    return hull
