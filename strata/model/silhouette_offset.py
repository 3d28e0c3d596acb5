"""The decimated surface offset along its normals until its outline fits the silhouettes it was made from
(the visual hull's silhouette consistency, thesis §3.2, kept through decimation and carving).

A hull or a carved volume meshed on a grid and then decimated lies inside the silhouettes' edges: thin parts
lose a fraction of a voxel to the iso-level and the blur before marching cubes, and a quadric collapse keeps
each vertex near its planes' intersection, which on a convex edge lies inside the surface. Those pixels are
drawn with the background's colour in every view, where a photo shows the object. The offset surface

    x_v(δ) = x_v + δ w_v n_v,   n_v the area-weighted normal at vertex v,

moves only what some view's outline passes through: w_v = 1 where vertex v projects within
:data:`OUTLINE_BAND` pixels of the edge of the mesh's drawn silhouette in some view with its normal grazing
(|n_v·r̂| < :data:`OUTLINE_COS`, r̂ toward the camera), else 0, then averaged once with its one-ring so the offset
fades out over an edge. A concavity no silhouette shows (a bowl in a box's top) and faces no outline crosses
stay where the carving or the hull put them; moving every vertex (``outline=False``) doubled the bowl's error
on ``bench/mvs.py``'s dented box. The surface is drawn from the training cameras for candidate offsets
δ = t·h (h the grid's spacing, t in :data:`CANDIDATES`, then halfway steps around the best), and the δ that
minimizes the summed symmetric difference of the silhouettes,

    E(δ) = Σ_v |S_v(δ) ⊕ M_v|,   S_v(δ) the pixels whose centre the offset mesh covers in view v, M_v its mask,

is kept: E trades pixels the mesh leaves undrawn inside the masks (δ too small) against pixels it spills
outside them (δ too large), both measured on the photos the model is built from. δ = 0 is a candidate, so a
surface that already fits stays as it is. Where none of the outward candidates beats 0, the search goes
inward in steps of :data:`INWARD_STEP` while each step lowers E by at least :data:`INWARD_GAIN` of E(0) (down
to −:data:`MAX_OFFSET`): a surface that stands outside the object's outline (a hull carved from masks wider
than the object, then fitted to them eroded by the margin) is pulled in to it. At most :data:`VIEWS` views,
spread over the capture, are drawn for each candidate. Masks known to be wider than the object by ``margin``
pixels (a recipe that dilates more than it erodes, as the Middlebury dino's does to stay conservative) are
eroded by that much first, so the surface fits the object's outline rather than the margin.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize

CANDIDATES = (0.0, 0.25, 0.5, 0.75, 1.0)  # in grid spacings; refined by ±⅛ around the best
# A step of the inward search: grid spacings, and the share of E(0) it must remove to be taken (on a surface
# that fits, E barely changes over a step either way, and a step for a few pixels cost held-out views)
INWARD_STEP, INWARD_GAIN = 0.5, 0.02
VIEWS = 24
MAX_OFFSET = 4.0  # grid spacings an offset may be, either way
OUTLINE_BAND, OUTLINE_COS = 2, 0.35  # pixels from a drawn silhouette's edge; |cos| of a grazing normal


@dataclass(frozen=True, eq=False)
class SilhouetteOffset:
    """The offset mesh, its offset in grid spacings, and the silhouettes' symmetric difference before and
    after as fractions of the masks' pixels."""

    mesh: TriangleMesh
    offset: float
    before: float
    after: float


def symmetric_difference(mesh: TriangleMesh, cameras: Sequence[Camera], masks: Sequence[np.ndarray]) -> int:
    """Σ_v |S_v ⊕ M_v|: pixels where the mesh's rasterized silhouette and the mask disagree, over the views."""
    return sum(int(np.count_nonzero(rasterize(mesh.positions, mesh.faces, c).mask != m))
               for c, m in zip(cameras, masks, strict=True))


def outline_weights(mesh: TriangleMesh, cameras: Sequence[Camera], band: int = OUTLINE_BAND,
                    grazing: float = OUTLINE_COS) -> np.ndarray:
    """Per vertex, 1 where it lies on the outline of the mesh's drawn silhouette in some view (projected within
    ``band`` pixels of its edge, its normal within acos(``grazing``) of perpendicular to the view ray), else 0;
    then averaged once with its neighbours' so that the offset fades out over one ring of edges."""
    p = mesh.positions.astype(np.float64)
    normals = mesh.vertex_normals().astype(np.float64)
    on = np.zeros(len(p), dtype=bool)
    for camera in cameras:
        drawn = rasterize(p, mesh.faces, camera).mask
        edge = drawn & ~ndimage.binary_erosion(drawn)
        near = ndimage.binary_dilation(edge, iterations=band)
        pixels, z = camera.project(p)
        u, v = np.rint(pixels[:, 0]), np.rint(pixels[:, 1])
        inside = (z > 0) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        ray = camera.centre - p
        cos = np.abs(np.einsum("ij,ij->i", normals, ray)) / np.linalg.norm(ray, axis=1)
        hit = inside & (cos < grazing)
        hit[hit] = near[v[hit].astype(np.int64), u[hit].astype(np.int64)]
        on |= hit
    w = on.astype(np.float64)
    f = mesh.faces
    total, count = np.zeros(len(p)), np.zeros(len(p))
    for a, b in ((0, 1), (1, 2), (2, 0)):  # on a closed, consistently wound mesh each neighbour follows once
        np.add.at(total, f[:, a], w[f[:, b]])
        np.add.at(count, f[:, a], 1.0)
    return 0.5 * w + 0.5 * total / np.maximum(count, 1.0)


def without_margin(masks: Sequence[np.ndarray], margin: int) -> list[np.ndarray]:
    """The masks eroded by a disk of ``margin`` pixels: the object's outline, where a recipe made them that much
    wider."""
    if margin < 0:
        raise InputError("capture", "mask margin", f"expected pixels ≥ 0, got {margin}")
    disk = np.hypot(*np.mgrid[-margin:margin + 1, -margin:margin + 1]) <= margin
    return [ndimage.binary_erosion(m, disk) if margin else np.asarray(m, dtype=bool) for m in masks]


def offset_to_silhouettes(mesh: TriangleMesh, cameras: Sequence[Camera], masks: Sequence[np.ndarray],
                          spacing: float, offset: float | None = None, margin: int = 0,
                          outline: bool = True) -> SilhouetteOffset:
    """``mesh`` moved ``offset`` grid spacings along its vertex normals; ``offset`` None chooses it by the
    silhouettes, eroded by ``margin`` pixels (see the module)."""
    if len(cameras) != len(masks):
        raise InputError("capture", "masks", f"{len(masks)} masks for {len(cameras)} cameras")
    if not np.isfinite(spacing) or spacing <= 0:
        raise InputError("capture", "grid spacing", f"expected a positive length, got {spacing}")
    pick = np.unique(np.linspace(0, len(cameras) - 1, min(VIEWS, len(cameras))).round().astype(np.int64))
    cams = [cameras[i] for i in pick]
    ms = without_margin([masks[i] for i in pick], margin)
    normals = mesh.vertex_normals().astype(np.float64)
    if outline:
        normals *= outline_weights(mesh, cams)[:, None]
    base = mesh.positions.astype(np.float64)

    def moved(t: float) -> TriangleMesh:
        return TriangleMesh((base + t * spacing * normals).astype(mesh.positions.dtype), mesh.faces, mesh.uvs,
                            mesh.normals)

    total = max(sum(int(m.sum()) for m in ms), 1)
    errors: dict[float, int] = {}

    def error(t: float) -> int:
        if t not in errors:
            errors[t] = symmetric_difference(moved(t), cams, ms)
        return errors[t]

    if offset is None:
        best = min(CANDIDATES, key=error)
        if best == 0:
            gain = INWARD_GAIN * error(0.0)
            while best - INWARD_STEP >= -MAX_OFFSET and error(best - INWARD_STEP) < error(best) - gain:
                best -= INWARD_STEP
        step = (CANDIDATES[1] - CANDIDATES[0]) / 2
        lowest = -MAX_OFFSET if best < 0 else 0.0
        best = min((t for t in (best - step, best, best + step) if t >= lowest), key=error)
    else:
        best = float(offset)
        if not -MAX_OFFSET <= best <= MAX_OFFSET:
            raise InputError("--offset", "offset",
                             f"expected grid spacings in −{MAX_OFFSET}..{MAX_OFFSET}, got {offset}")
    before, after = error(0.0), error(best)
    return SilhouetteOffset(moved(best) if best else mesh, best, before / total, after / total)
