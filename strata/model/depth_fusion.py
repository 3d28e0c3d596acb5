"""Fusion of per-view depth maps into the visual hull by space carving (multi-view stereo bounded by the hull;
thesis §7.1.1), and the whole refinement: hull → depth maps (:mod:`strata.model.plane_sweep`) → carved volume
→ surface.

**Consistency.** A depth d_i(p) of view i back-projects to X. It is kept when at least ``consistent`` of i's
neighbour views j have a depth at X's pixel q_j that agrees with X's own depth in j:
|d_j(q_j) − z_j(X)| ≤ τ_c (τ_c = ``agreement`` voxels, see below). A wrong match rarely lands on the
same point in two other views, a right one does; what is left are depths that at least three views agree on.

**Carving.** The volume is an isotropic grid of voxels over the hull's box (``resolution`` along its longest
side), voxel centres X. The hull's occupancy is the voxels inside every silhouette they project into (as
:mod:`strata.capture.voxel_carving`). Each view i with a kept depth at X's pixel votes, with s = d_i − z_i(X):
*free* when s > 0 (X lies in front of a surface that view saw through it: it is empty space), *surface* when
−m ≤ s ≤ 0 (X lies within m = ``margin`` voxels behind what i saw), nothing when X is deeper (occluded there).
The surface is thus left between the last free and the first solid voxel centres: unbiased, where a margin on
the free side would leave it m in front. A voxel is carved when
its free votes are at least ``min_free`` and at least its surface votes: two views must agree that it is empty,
and the views that see a surface at it outvote a lone bad match. Views that saw nothing there say nothing, so
where the photos have no texture the hull stays. Of what is left, the largest connected part is kept and its
interior cavities are filled (a carved bubble inside the object is no surface any view could see).

**Silhouettes kept.** Carving may cut through a thin part (lego's rods) that a bad depth crossed. So the carved
solid's own surface (blurred and meshed as below) is rasterized into every view, and the silhouette pixels it
leaves uncovered are *lost*; a carved voxel whose centre falls on a lost pixel in at least ``restore`` views (3:
one view's lost pixel would bring back every voxel along its ray, in front of the surface too) is put back, and
this is repeated until none is (at most 4 passes). What is put back is kept even where it does not touch the
rest (a rod's foot is hidden behind its base in every view, so only the rod above it comes back). On lego
(80 views, one set of depth maps) DT scores 19.22 dB with the earlier rule (splatted surface voxels, one view
enough), 18.70 with this one and one view, 19.54 with two and 19.68 with three (docs/architecture.md).

**Later rounds** (:class:`MVSConfig` ``rounds``): the carved surface is rasterized into every view, the sweep
searches again from it with windows on its tangent planes, and a neighbour counts for a candidate only where the
candidate is not behind the neighbour's carved surface by more than ``margin``; the new depths replace the old
where they exist, and the hull is carved again.

**Why carving, not TSDF fusion.** Carving only removes what at least two views see through, so where the
photos have no texture, or disagree, the result is the hull, never worse than it and never outside it; a TSDF
(a weighted mean of truncated signed distances) averages the bad depths in with the good and needs the hull as
a fallback wherever no view has a depth anyway. A sub-voxel surface from the same kept depths was measured and
lost: on lego (80 build / 20 held out, DT 16/4/4) carving gives 18.91 dB, a TSDF over the carved surface's band
(μ = 3 voxels, the solid's own clipped distance as a prior, clipped to the hull) 17.99, its per-voxel median
18.05, and the median with the silhouette restore re-applied 18.46; on a dented box it did follow the bowl
closer (mean error in the bowl 0.0083 → 0.0032), so averaging depths helps where they are good and hurts where
they are wrong, and lego's are wrong often enough (docs/architecture.md, issue 12).

**Surface.** The occupancy, blurred by a Gaussian of σ = ``smooth`` voxels, is meshed by scikit-image's
marching cubes at ½ (padded, so the mesh is closed) and decimated like the hull
(:mod:`strata.model.simplify`). Memory: the grid's occupancy (1 byte a voxel) and its float32 copy, plus the
depth maps (4 bytes a pixel a view at the matching scale).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange
from scipy import ndimage
from skimage.measure import marching_cubes

from strata.core import fields
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.memory import check_fits
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.core.rasterize import rasterize
from strata.model.plane_sweep import DepthMap, SweepConfig, SweepInputs, prepare, stacked, sweep_depths
from strata.model.simplify import decimate

BYTES_PER_VOXEL = 6  # occupancy, its float32 blur and marching cubes' working copy
MAX_ROUNDS = 8


@dataclass(frozen=True)
class FusionConfig:
    """Voxels along the hull box's longest side, least agreeing neighbour views for a depth to be kept and how
    close they must agree, least views that see a voxel as empty to carve it, how far behind a depth a voxel
    still counts as that depth's surface, blur before marching cubes, and in how many views a carved voxel
    must fall on a silhouette pixel the carved volume no longer covers to be put back (0: never).

    Agreement, margin and blur are lengths in voxels of the grid, or of a ``reference``-voxel grid over the same
    box where the grid is finer: they describe the depth maps' noise, which does not shrink with the voxels.
    (Counted in the grid's own voxels, a 384 grid tightened them by 1.5 and lego's held-out DT fell from 19.0 to
    15.8 dB.) A coarser grid keeps them in its own voxels, which its discretization needs. The default grid is
    384 (docs/architecture.md, "The fusion grid": lego +0.25 dB held out against 256, dino47 +0.11, the dino
    ring −0.07, for 15 % more time)."""

    resolution: int = 384
    consistent: int = 2
    agreement: float = 2.0
    min_free: int = 2
    margin: float = 3.0
    smooth: float = 0.5
    restore: int = 3
    reference: int = 256

    def checked(self) -> FusionConfig:
        if not 16 <= self.resolution <= 1024:
            raise InputError("--mvs", "fusion resolution", f"{self.resolution} is outside 16..1024")
        if not 16 <= self.reference <= 1024:
            raise InputError("--mvs", "fusion reference", f"{self.reference} is outside 16..1024")
        if self.consistent < 0 or self.min_free < 1 or self.restore < 0:
            raise InputError("--mvs", "fusion votes", f"need consistent ≥ 0, min_free ≥ 1 and restore ≥ 0, got "
                             f"{self.consistent}, {self.min_free} and {self.restore}")
        fields.number(self.agreement, "--mvs", "fusion agreement", positive=True)
        fields.number(self.margin, "--mvs", "fusion margin", minimum=0)
        fields.number(self.smooth, "--mvs", "fusion smooth", minimum=0)
        return self


@dataclass(frozen=True)
class MVSConfig:
    """The refinement's two stages: the sweep (:class:`~strata.model.plane_sweep.SweepConfig`) and the fusion,
    repeated ``rounds`` times: each later sweep starts from the carved surface and takes its occlusions from it."""

    sweep: SweepConfig = field(default_factory=SweepConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    rounds: int = 2


@dataclass(frozen=True, eq=False)
class Fusion:
    """The carved surface (full resolution, before decimation), the grid (lo, spacing, shape), the fraction of
    the hull's voxels carved, of depth-map pixels kept by the consistency check."""

    mesh: TriangleMesh
    lo: np.ndarray
    spacing: float
    shape: tuple[int, int, int]
    carved: float
    kept: float


def _points(depth: DepthMap) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) with a depth and their world points (n, 3)."""
    v, u = np.nonzero(depth.valid)
    cam = depth.camera
    rays = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64) @ np.linalg.inv(cam.K).T
    xc = rays * depth.depth[v, u, None].astype(np.float64)
    return np.stack([u, v], axis=1), (xc - cam.t) @ cam.R


def consistent_depths(depths: Sequence[DepthMap], neighbours: np.ndarray, tolerance: float, least: int
                      ) -> list[DepthMap]:
    """Each map with only the depths that at least ``least`` of its neighbours' maps agree with (|Δz| ≤
    ``tolerance``, world units)."""
    if least == 0:
        return list(depths)
    out = []
    for i, d in enumerate(depths):
        pixels, X = _points(d)
        agree = np.zeros(len(X), dtype=np.int64)
        for j in neighbours[i]:
            if j < 0:
                continue
            other = depths[j]
            uv, z = other.camera.project(X)
            with np.errstate(invalid="ignore"):
                inside = other.camera.in_image(uv) & (z > 0)
            iu = np.clip(np.rint(np.nan_to_num(uv[:, 0])), 0, other.camera.width - 1).astype(np.int64)
            iv = np.clip(np.rint(np.nan_to_num(uv[:, 1])), 0, other.camera.height - 1).astype(np.int64)
            dj = other.depth[iv, iu]
            with np.errstate(invalid="ignore"):
                agree += inside & (np.abs(dj - z) <= tolerance)
        keep = agree >= least
        depth = np.full_like(d.depth, np.nan)
        depth[pixels[keep, 1], pixels[keep, 0]] = d.depth[pixels[keep, 1], pixels[keep, 0]]
        out.append(DepthMap(d.camera, depth, d.score, d.uniqueness))
    return out


@njit(cache=True, inline="always")
def _nearest_pixel(P, x, y, z):
    """Camera z (P's third row) of the point (x, y, z), and the column and row of the pixel it falls in (the
    nearest pixel centre; meaningless where z ≤ 0)."""
    hz = P[2, 0] * x + P[2, 1] * y + P[2, 2] * z + P[2, 3]
    if hz <= 0.0:
        return hz, -1, -1
    pu = math.floor((P[0, 0] * x + P[0, 1] * y + P[0, 2] * z + P[0, 3]) / hz + 0.5)
    pv = math.floor((P[1, 0] * x + P[1, 1] * y + P[1, 2] * z + P[1, 3]) / hz + 0.5)
    return hz, pu, pv


@njit(cache=True, parallel=True)
def _carve(lo, h, shape, mask_P, masks, mask_sizes, depth_P, depths, depth_sizes, margin, min_free, occupancy,
           carved):
    """Hull occupancy (inside every silhouette) and carving by depth votes, per voxel centre lo + (i, j, k) h."""
    V = mask_P.shape[0]
    D = depth_P.shape[0]
    for i in prange(shape[0]):
        x = lo[0] + i * h
        for j in range(shape[1]):
            y = lo[1] + j * h
            for k in range(shape[2]):
                z = lo[2] + k * h
                inside = True
                for c in range(V):
                    hz, pu, pv = _nearest_pixel(mask_P[c], x, y, z)
                    if hz <= 0.0:
                        continue
                    if 0 <= pu < mask_sizes[c, 0] and 0 <= pv < mask_sizes[c, 1] and not masks[c, pv, pu]:
                        inside = False
                        break
                occupancy[i, j, k] = inside
                if not inside:
                    continue
                free = 0
                surface = 0
                for c in range(D):
                    hz, pu, pv = _nearest_pixel(depth_P[c], x, y, z)
                    if hz <= 0.0:
                        continue
                    if not (0 <= pu < depth_sizes[c, 0] and 0 <= pv < depth_sizes[c, 1]):
                        continue
                    d = depths[c, pv, pu]
                    if not (d == d):
                        continue
                    s = d - hz
                    if s > 0.0:
                        free += 1
                    elif s >= -margin:
                        surface += 1
                carved[i, j, k] = free >= min_free and free >= surface


@njit(cache=True, parallel=True)
def _lost_counts(points, P, lost, sizes, counts):
    """Per point, the views in which it projects onto a lost pixel."""
    for n in prange(points.shape[0]):
        x, y, z = points[n, 0], points[n, 1], points[n, 2]
        c = 0
        for view in range(P.shape[0]):
            hz, pu, pv = _nearest_pixel(P[view], x, y, z)
            if hz <= 0.0:
                continue
            if 0 <= pu < sizes[view, 0] and 0 <= pv < sizes[view, 1] and lost[view, pv, pu]:
                c += 1
        counts[n] = c


def _cleaned(solid: np.ndarray) -> np.ndarray:
    """The largest connected part of ``solid`` with its interior cavities filled."""
    labels, count = ndimage.label(solid)
    if count > 1:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        solid = labels == int(np.argmax(sizes))
    del labels
    return ndimage.binary_fill_holes(solid)


def surface_of(solid: np.ndarray, lo: np.ndarray, h: float, smooth: float) -> TriangleMesh:
    """The closed surface of a voxel ``solid`` (voxel (i, j, k) centred at lo + (i, j, k) h): the occupancy
    blurred by a Gaussian of σ = ``smooth`` voxels, meshed by marching cubes at ½ (padded, so it is closed)."""
    volume = np.pad(solid, 1).astype(np.float32)
    if smooth > 0:
        volume = ndimage.gaussian_filter(volume, smooth)
    verts, faces, _, _ = marching_cubes(volume, level=0.5, spacing=(h, h, h))
    del volume
    return TriangleMesh((verts + (lo - h)).astype(np.float64), faces[:, ::-1].astype(np.int64))


def restored(solid: np.ndarray, hull: np.ndarray, lo: np.ndarray, h: float, smooth: float,
             cameras: Sequence[Camera], masks: Sequence[np.ndarray], least: int, passes: int = 4
             ) -> tuple[np.ndarray, TriangleMesh]:
    """``solid`` with the carved voxels of ``hull`` put back that fall, in at least ``least`` views, on a
    silhouette pixel that the solid's own surface (:func:`surface_of`, rasterized) does not cover; repeated
    ``passes`` times (a voxel put back may still be blurred away); and the restored solid's surface. What is put
    back is kept even where it does not touch the rest: where a rod meets its base, the views see the base, so
    the rod's foot is not on a lost pixel."""
    carved = np.argwhere(hull & ~solid)
    centres = (carved * h + lo).astype(np.float64)
    P = np.stack([c.P for c in cameras])
    sizes = np.array([[c.width, c.height] for c in cameras], dtype=np.int64)
    out = solid
    for _ in range(passes):
        mesh = surface_of(out, lo, h, smooth)
        lost = np.zeros((len(cameras), sizes[:, 1].max(), sizes[:, 0].max()), dtype=np.bool_)
        for k, (cam, mask) in enumerate(zip(cameras, masks, strict=True)):
            lost[k, :cam.height, :cam.width] = mask & ~rasterize(mesh.positions, mesh.faces, cam).mask
        counts = np.zeros(len(carved), dtype=np.int64)
        _lost_counts(centres, P, lost, sizes, counts)
        back = (counts >= least) & ~out[carved[:, 0], carved[:, 1], carved[:, 2]]
        if not back.any():
            return out, mesh  # the surface of what is returned
        out = out.copy()
        out[carved[back, 0], carved[back, 1], carved[back, 2]] = True
        out = ndimage.binary_fill_holes(out)  # not only the largest part: a rod may be put back apart from its base
    return out, surface_of(out, lo, h, smooth)


def fuse(cameras: Sequence[Camera], masks: Sequence[np.ndarray], depths: Sequence[DepthMap], neighbours: np.ndarray,
         bounds: tuple[np.ndarray, np.ndarray], config: FusionConfig = FusionConfig()) -> Fusion:
    """The hull (of ``masks``) carved by the depth maps, as a closed full-resolution mesh (see the module)."""
    config = config.checked()
    if not len(cameras) == len(masks) == len(depths):
        raise InputError("capture", "views", f"{len(cameras)} cameras, {len(masks)} masks, {len(depths)} depth maps")
    for cam, m in zip(cameras, masks, strict=True):
        if np.shape(m) != (cam.height, cam.width):
            raise InputError(cam.name or "masks", "mask", f"is {np.shape(m)[::-1]}, camera says "
                             f"{cam.width}×{cam.height}")
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(hi > lo):
        raise InputError("hull", "bounding box", "expected finite lo < hi")
    h = float((hi - lo).max()) / (config.resolution - 1)
    unit = max(h, float((hi - lo).max()) / (config.reference - 1))  # the tolerances' unit (see FusionConfig)
    lo = lo - 2 * h
    shape = tuple(int(s) for s in np.ceil((hi - lo) / h).astype(np.int64) + 3)
    check_fits(int(np.prod(shape)) * BYTES_PER_VOXEL, "--mvs", "fusion resolution",
               f"the fusion grid {shape[0]}×{shape[1]}×{shape[2]} voxels")
    kept = consistent_depths(depths, neighbours, config.agreement * unit, config.consistent)
    total = sum(int(d.valid.sum()) for d in depths)
    mask_stack, mask_sizes = stacked([np.asarray(m, dtype=np.bool_) for m in masks], False, np.bool_)
    depth_stack, depth_sizes = stacked([d.depth for d in kept], np.nan)
    occupancy = np.zeros(shape, dtype=np.bool_)
    carved = np.zeros(shape, dtype=np.bool_)
    _carve(lo, h, np.array(shape, dtype=np.int64), np.stack([c.P for c in cameras]), mask_stack, mask_sizes,
           np.stack([d.camera.P for d in kept]), depth_stack, depth_sizes, config.margin * unit, config.min_free,
           occupancy, carved)
    del mask_stack, depth_stack
    hull_voxels = int(occupancy.sum())
    if hull_voxels == 0:
        raise InputError("masks", "silhouettes", "the hull is empty at the fusion grid's resolution")
    solid = _cleaned(occupancy & ~carved)
    del carved
    smooth = config.smooth * unit / h
    if config.restore > 0:
        solid, mesh = restored(solid, occupancy, lo, h, smooth, cameras, masks, config.restore)
    else:
        mesh = surface_of(solid, lo, h, smooth)
    carved_fraction = 1.0 - float(solid.sum()) / hull_voxels
    del solid
    return Fusion(mesh, lo, h, shape, carved_fraction, sum(int(d.valid.sum()) for d in kept) / max(total, 1))


def refine_by_stereo(mesh: TriangleMesh, photos: Callable[[int], np.ndarray], masks: Sequence[np.ndarray],
                     cameras: Sequence[Camera], faces: int, config: MVSConfig = MVSConfig(),
                     log: StageLog | None = None, progress: Callable[[str, int, int], object] | None = None
                     ) -> tuple[TriangleMesh, TriangleMesh]:
    """The hull ``mesh`` carved where the photos agree there is empty space, decimated to ``faces``, and the carved
    surface at the grid's full resolution: depth maps by plane sweep (stage ``sweep``), fused into the hull's
    volume (``fuse``), decimated (``simplify``)."""
    log = log if log is not None else StageLog()
    if not 1 <= config.rounds <= MAX_ROUNDS:
        raise InputError("--mvs-rounds", "rounds", f"{config.rounds} is outside 1..{MAX_ROUNDS}")
    if len(cameras) != len(masks):
        raise InputError("capture", "masks", f"{len(masks)} masks for {len(cameras)} cameras")
    with log.stage("sweep") as entry:
        inputs: SweepInputs = prepare(cameras, photos, mesh, config.sweep)
        depths, _ = sweep_depths(cameras, photos, mesh, config.sweep,
                                 None if progress is None else lambda: progress("sweep", 1, len(cameras)), inputs)
        searched = sum(int(np.isfinite(hd).sum()) for hd in inputs.hull_depth)
        entry["coverage"] = round(sum(int(d.valid.sum()) for d in depths) / max(searched, 1), 4)
        entry["bytes"] = sum(g.nbytes + hd.nbytes + d.depth.nbytes for g, hd, d in
                             zip(inputs.grey, inputs.hull_depth, depths, strict=True))
    with log.stage("fuse") as entry:
        fused = fuse(cameras, masks, depths, inputs.neighbours, mesh.bounds(), config.fusion)
        entry["carved"] = round(fused.carved, 4)
        entry["kept"] = round(fused.kept, 4)
        entry["faces"] = len(fused.mesh.faces)
    lo, hi = mesh.bounds()
    behind = config.fusion.margin * float((hi - lo).max()) / (config.fusion.reference - 1)
    for r in range(2, config.rounds + 1):
        with log.stage(f"sweep {r}") as entry:
            surface = [rasterize(fused.mesh.positions, fused.mesh.faces, cam).depth for cam in inputs.cameras]
            again, _ = sweep_depths(cameras, photos, mesh, config.sweep,
                                    None if progress is None else lambda r=r: progress(f"sweep {r}", 1, len(cameras)),
                                    inputs, surface, behind)
            depths = [merged(old, new) for old, new in zip(depths, again, strict=True)]
            del surface, again
        with log.stage(f"fuse {r}") as entry:
            fused = fuse(cameras, masks, depths, inputs.neighbours, mesh.bounds(), config.fusion)
            entry["carved"] = round(fused.carved, 4)
            entry["faces"] = len(fused.mesh.faces)
    del inputs
    with log.stage("simplify") as entry:
        vertices, tris = decimate(fused.mesh.positions, fused.mesh.faces, min(faces, len(fused.mesh.faces)))
        entry["faces"] = len(tris)
    return TriangleMesh(vertices, tris), fused.mesh


def merged(earlier: DepthMap, later: DepthMap) -> DepthMap:
    """``later``'s depths where it has one, ``earlier``'s elsewhere."""
    take = later.valid
    return DepthMap(later.camera, *(np.where(take, b, a) for a, b in ((earlier.depth, later.depth),
                    (earlier.score, later.score), (earlier.uniqueness, later.uniqueness))))
