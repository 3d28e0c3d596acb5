"""Drawing a displacement-mapped model (thesis ch. 5) by one of its techniques, as a shaded :class:`Frame`.

``tetra``: GPU ray casting of the tetrahedral displacement volumes (tight volumes, variable sampling);
``planar``: the §5.2.1 algorithm, for a model whose base is one rectangle; ``pom``: parallax occlusion
mapping (16 steps) and ``bump``: normal mapping on the base mesh, the baselines that keep the base's
silhouette; ``software-tetra``: the CPU reference of ``tetra``. The surface is Lambert-shaded by its normal
map under one distant light: c = ρ (a + (1 − a) max(n·l, 0)), ρ = 0.8, a = 0.15.
"""

from __future__ import annotations

import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.model.displacement_bake import DisplacementMap
from strata.render.displacement_raycast import raycast_displaced
from strata.render.displacement_volume import DisplacedFrame, RaycastOptions, shade
from strata.render.frame import Frame

DISPLACEMENT_TECHNIQUES: tuple[str, ...] = ("tetra", "planar", "pom", "bump", "software-tetra")
ALBEDO, AMBIENT = 0.8, 0.15
FAST = RaycastOptions(tight=True, variable=True)


def rectangle_of(dmap: DisplacementMap) -> np.ndarray:
    """The affine 4×4 (u, v, w) → model map of a base that is one rectangle (two triangles): w is along its unit
    normal starting at −scale, so the planar algorithm's [0, 1] height times 2·scale spans the map's
    [−s, s]; InputError otherwise."""
    mesh = dmap.base
    if len(mesh.faces) != 2:
        raise InputError("--technique", "planar", f"needs a model whose base is one rectangle (2 triangles), "
                         f"this one has {len(mesh.faces)}")
    uv, p = mesh.uvs.astype(np.float64), mesh.positions.astype(np.float64)
    # the affine map through three corners, checked on the fourth
    a = np.column_stack([uv[:3], np.ones(3)])
    coeff = np.linalg.lstsq(a, p[:3], rcond=None)[0]  # rows: ∂/∂u, ∂/∂v, origin
    if np.abs(np.column_stack([uv, np.ones(len(uv))]) @ coeff - p).max() > 1e-5 * np.ptp(p, axis=0).max():
        raise InputError("--technique", "planar", "the base is not a flat parallelogram in its texture coordinates")
    normal = mesh.normals.astype(np.float64).mean(axis=0)  # the side the displacement goes (not ∂u × ∂v: v runs
    normal /= np.linalg.norm(normal)  # down the image, so that cross product may point the other way)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = coeff[0], coeff[1], normal  # w in model units: the caster scales h by 2s
    m[:3, 3] = coeff[2] - normal * dmap.scale
    return m


class DisplacedRenderer:
    """Renders displacement-mapped models with one technique; reuse it across frames."""

    def __init__(self, technique: str) -> None:
        if technique not in DISPLACEMENT_TECHNIQUES:
            raise InputError("--technique", "technique", f"expected one of {', '.join(DISPLACEMENT_TECHNIQUES)}")
        self.technique = technique
        self._gpu = None
        if technique in ("tetra", "planar"):
            from strata.render.gpu.displacement_raycast import GpuDisplacement

            self._gpu = GpuDisplacement()
        elif technique in ("pom", "bump"):
            from strata.render.gpu.displacement_parallax import GpuParallax

            self._gpu = GpuParallax()

    def displaced(self, dmap: DisplacementMap, camera: Camera) -> DisplacedFrame:
        if self.technique == "tetra":
            return self._gpu.render(dmap, camera, FAST)
        if self.technique == "planar":
            rectangle, s = rectangle_of(dmap), max(dmap.scale, 1e-12)  # a flat map still draws its rectangle
            return self._gpu.render_planar((dmap.height + s) / (2 * s), 2 * s, rectangle, camera, FAST.samples)
        if self.technique in ("pom", "bump"):
            return self._gpu.render(dmap, camera, 16 if self.technique == "pom" else 0)
        return raycast_displaced(dmap, camera, options=FAST)

    def render(self, dmap: DisplacementMap, camera: Camera, light: np.ndarray) -> Frame:
        frame = self.displaced(dmap, camera)
        colour = ALBEDO * AMBIENT + (1 - AMBIENT) * shade(frame, light, ALBEDO)
        colour[~frame.mask] = 0.0
        return Frame(colour.astype(np.float32), frame.depth)

    def release(self) -> None:
        if self._gpu is not None:
            self._gpu.release()
