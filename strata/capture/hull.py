"""Shape from silhouette (thesis §3.2, §6.1.2): silhouettes + cameras → a closed hull mesh.

One entry point, :func:`visual_hull`, runs either the marching-intersections hull (``method="mi"``,
:mod:`strata.capture.marching_intersections` + :mod:`strata.capture.mi_surface`) or the dense voxel-carving
baseline (``method="voxel"``, :mod:`strata.capture.voxel_carving`) over the same grid. Decimation is the
model layer's job (:mod:`strata.model.simplify`).
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from strata.capture.bbox import check_bbox_seen, silhouette_bbox
from strata.capture.marching_intersections import Grid, carve
from strata.capture.mi_surface import SlabReducer, extract_surface
from strata.capture.voxel_carving import carve_voxels, voxel_surface
from strata.core import fields
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.memory import check_fits
from strata.core.mesh import TriangleMesh
from strata.core.profile import release_freed_memory

METHODS = ("mi", "voxel")
VOXEL_BYTES_PER_SAMPLE = 6  # the occupancy (1 byte) and marching cubes' padded float32 copy (4) and more


@dataclass
class HullConfig:
    """Settings of the visual hull; the defaults suit a turntable capture of a few dozen views."""

    resolution: int = 256  # N: rays per axis (MI) or samples per axis (voxel)
    method: str = "mi"
    bbox: tuple[np.ndarray, np.ndarray] | None = None  # None: from the silhouettes
    line_tolerance: float = 0.1  # MI line cache: pixels two rays' image lines may differ by (0 = exact)
    padding: float = 0.03  # fraction of the box's extent added on each side of a computed box


@dataclass
class HullResult:
    mesh: TriangleMesh  # the closed surface, float64 positions: full resolution, or MI's slabs reduced as made
    grid: Grid
    seconds: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: float = 0.0
    structure_mb: float = 0.0  # intervals (MI) or occupancy array (voxel)
    interpolated_vertices: int = 0



def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def visual_hull(cameras: list[Camera], masks: list[np.ndarray], config: HullConfig | None = None,
                progress: Callable[[], None] | None = None, source: str = "masks",
                reduce: SlabReducer | None = None) -> HullResult:
    """The visual hull of boolean silhouettes ``masks`` (one per camera) as a closed triangle mesh.

    ``reduce`` (MI only; the voxel baseline ignores it): the surface is made in slabs, each reduced by it as
    it is made (a decimation that keeps the slab's border, from the model layer), and joined, so the
    full-resolution surface is never held whole (:func:`strata.capture.mi_surface.extract_surface`).
    """
    config = config or HullConfig()
    if config.method not in METHODS:
        raise InputError("--method", "method", f"unknown {config.method!r}; choose one of {', '.join(METHODS)}")
    if not 8 <= config.resolution <= 4096:
        raise InputError("--resolution", "resolution", f"{config.resolution} is outside 8..4096")
    fields.number(config.line_tolerance, "--line-tolerance", "line_tolerance", minimum=0)
    if config.method == "voxel":
        check_fits(config.resolution**3 * VOXEL_BYTES_PER_SAMPLE, "--resolution", "resolution",
                   f"voxel carving {config.resolution}³ samples (about {VOXEL_BYTES_PER_SAMPLE} bytes a sample)")
    if len(cameras) != len(masks):
        raise InputError(source, "masks", f"{len(masks)} masks for {len(cameras)} cameras")
    for cam, m in zip(cameras, masks, strict=True):
        if m.shape != (cam.height, cam.width):
            raise InputError(cam.name or source, "mask", f"is {m.shape[1]}×{m.shape[0]}, camera says "
                             f"{cam.width}×{cam.height}")
        if not m.any():
            raise InputError(cam.name or source, "mask", "empty: no pixel is marked as object")
    t0 = time.perf_counter()
    if config.bbox is None:
        lo, hi = silhouette_bbox(cameras, masks, config.padding, source)
    else:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in config.bbox)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(hi > lo):
            raise InputError("--bbox", "bounding box", "expected finite lo < hi")
        check_bbox_seen(cameras, lo, hi)
    grid = Grid(lo, hi, config.resolution)
    seconds = {"bbox": time.perf_counter() - t0}
    t0 = time.perf_counter()
    if config.method == "mi":
        hull = carve(grid, cameras, masks, config.line_tolerance, progress)
        seconds["carve"] = time.perf_counter() - t0
        structure_mb = hull.nbytes / 2**20
        if hull.is_empty:
            raise InputError(source, "silhouettes", "the hull is empty: no point is inside every silhouette")
        release_freed_memory()  # the views' interval arrays, replaced as each view carved: tens of MB
        t0 = time.perf_counter()
        surface = extract_surface(hull, reduce)
        vertices, faces, interpolated = surface.vertices, surface.faces, surface.interpolated_vertices
        del hull
    else:
        occupancy = carve_voxels(grid, cameras, masks, progress)
        seconds["carve"] = time.perf_counter() - t0
        structure_mb = occupancy.nbytes / 2**20
        if not occupancy.any():
            raise InputError(source, "silhouettes", "the hull is empty: no point is inside every silhouette")
        t0 = time.perf_counter()
        vertices, faces = voxel_surface(grid, occupancy)
        interpolated = 0
        del occupancy
    seconds["surface"] = time.perf_counter() - t0
    return HullResult(TriangleMesh(vertices, faces), grid, seconds, _peak_rss_mb(), structure_mb, interpolated)
