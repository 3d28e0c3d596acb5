"""Parallax occlusion mapping (POM) and bump (normal) mapping of displacement maps on the GPU: the common game
techniques the tetrahedral ray caster (:mod:`.displace`) is compared with.

The base mesh's triangles are rasterized as they are; per fragment (``parallax.frag``) the view ray through the
base point is taken to tangent space (u, v, h) by the inverse of the interpolated frame J = [T B N], with T =
∂P/∂u and B = ∂P/∂v per vertex (computed on the CPU from the UVs, :func:`tangent_frame`) and N the base's
unnormalized normal along which d displaces. The ray is sampled at ``steps`` + 1 points from h = +s to h = −s
(s = max |d|) against the R32F height texture (LINEAR, CLAMP_TO_EDGE), the first crossing below the height
field is secant-refined, and the fragment's uv moves to the hit's. The geometry does not move, so the depth is
the base surface's camera z and the silhouette is the base mesh's (POM's known flaw). ``steps = 0`` is bump
mapping: the normal map at the base point's own uv. The shading normal is looked up on the CPU from the
output uv, as :class:`~.displace.GpuDisplacement` does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.render.displacement_volume import DisplacedFrame, HitAppearance, finish_frame
from strata.render.gpu.base import GpuBase, clip_matrix
from strata.render.gpu.context import (
    column_major,
    float_texture,
    set_uniforms,
)

if TYPE_CHECKING:
    from strata.core.mesh import TriangleMesh
    from strata.model.displacement_bake import DisplacementMap


def tangent_frame(mesh: TriangleMesh) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex T = ∂P/∂u and B = ∂P/∂v (n, 3) float64: each face's exact ones ([E₁ E₂] [ΔUV₁ ΔUV₂]⁻¹),
    averaged at the vertices with the faces' areas as weights (faces with degenerate UVs left out)."""
    p = np.asarray(mesh.positions, np.float64)
    uv = np.asarray(mesh.uvs, np.float64)
    f = np.asarray(mesh.faces, np.int64)
    e1, e2 = p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.abs(det) > 1e-12 * np.maximum(np.abs(d1).sum(1) * np.abs(d2).sum(1), 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    t_face = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv
    b_face = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv
    area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)[:, None] * ok[:, None]
    t = np.zeros_like(p)
    b = np.zeros_like(p)
    w = np.zeros(len(p))
    for k in range(3):
        np.add.at(t, f[:, k], area * t_face)
        np.add.at(b, f[:, k], area * b_face)
        np.add.at(w, f[:, k], area[:, 0])
    w = np.maximum(w, 1e-300)[:, None]
    return t / w, b / w


class GpuParallax(GpuBase):
    """Parallax occlusion / bump mapping of :class:`~strata.model.displacement_bake.DisplacementMap` surfaces on a
    moderngl context (its own headless EGL one by default)."""

    def __init__(self, ctx: moderngl.Context | None = None):
        super().__init__(ctx)
        self._target = self.float_target()

    @property
    def parallax_program(self) -> moderngl.Program:
        return self.program("parallax.vert", "parallax.frag")

    def render(self, dmap: DisplacementMap, camera: Camera, steps: int = 16) -> DisplacedFrame:
        """``dmap`` (object frame = world) seen by ``camera`` with ``steps`` march steps (0: bump mapping):
        depth (the base surface's camera z, +∞ empty), uv (offset), normal (the normal map there), face."""
        if steps < 0:
            raise ValueError("steps must be ≥ 0")
        mesh = dmap.base
        if mesh.uvs is None or mesh.normals is None:
            raise ValueError("the displacement map's base mesh needs uvs and normals")
        self.make_current()
        return self._render(dmap, camera, steps)

    def _render(self, dmap: DisplacementMap, camera: Camera, steps: int) -> DisplacedFrame:
        self.cache.collect()
        vao, _vbo, _ibo = self.cache.get(dmap, "pom_vao", lambda: self._geometry(dmap.base))
        height = self.cache.get(dmap, "pom_height", lambda: float_texture(self.ctx, dmap.height))
        pos = np.asarray(dmap.base.positions, np.float64)
        z = camera.to_camera(pos)[:, 2]
        span = max(float(z.max() - z.min()), 1e-6)
        far = max(float(z.max()) + 0.05 * span, 1e-3)
        near = max(float(z.min()) - 0.05 * span, 1e-4 * far)
        view = np.eye(4)
        view[:3, :3], view[:3, 3] = camera.R, camera.t
        fbo = self.begin_hit_pass(self._target, camera)
        height.use(0)
        set_uniforms(self.parallax_program, mvp=column_major(clip_matrix(camera, near, far) @ view),
                     view=column_major(view), height=0, origin=camera.centre, scale=dmap.scale, steps=steps)
        vao.render(moderngl.TRIANGLES)
        depth, uv, face = self.read_hits(fbo, camera)
        return finish_frame(dmap.normals, depth, uv, face, np.eye(3), {})

    # -- internals --------------------------------------------------------------------------------

    def _geometry(self, mesh: TriangleMesh):
        t, b = tangent_frame(mesh)
        data = np.hstack([mesh.positions, mesh.uvs, mesh.normals, t, b]).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(np.asarray(mesh.faces, np.int32).tobytes())
        vao = self.ctx.vertex_array(self.parallax_program, [(vbo, "3f 2f 3f 3f 3f", "in_position", "in_uv", "in_normal",
                                                    "in_tangent", "in_bitangent")], ibo)
        return vao, vbo, ibo


class Pom(GpuParallax):
    """The ``pom`` technique: parallax occlusion mapping with 16 steps (a baseline)."""

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None) -> DisplacedFrame:
        return self.render(dmap, camera, 16)


class Bump(GpuParallax):
    """The ``bump`` technique: normal mapping on the base mesh (a baseline)."""

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None) -> DisplacedFrame:
        return self.render(dmap, camera, 0)
