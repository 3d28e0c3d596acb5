"""The blend technique: dynamic textures by multi-pass fixed-function framebuffer blending (thesis §4.5.1).

The RGB texture is t = Σ_c col_c (P_c,0 + Σ_p y_c,p P_c,p), with P_c,p channel c's planes (the mean, then the
basis images) and col_c column c of the YUV → RGB matrix. Each plane's RGB image Q = P ⊗ col_c is split into
non-negative halves Q⁺ = max(Q, 0) and Q⁻ = max(−Q, 0) (per RGB component), so Q = Q⁺ − Q⁻ and every texture a
pass samples is non-negative, as fixed-function texturing of unsigned images requires. For weight y (1 for a
mean), y·Q = |y| Q^(sgn y) − |y| Q^(−sgn y): the pass draws the half scaled by |y| and the blend equation adds it
(GL_FUNC_ADD) or takes it off (GL_FUNC_REVERSE_SUBTRACT: dst − src). Halves that are zero everywhere and
weights that are 0 are skipped.

The first pass (the Y mean's positive half, always drawn) replaces colour and writes depth (test LESS); the
others test LEQUAL against it with depth writes off, so only the visible surface accumulates. The halves are
RGB32F textures and the framebuffer RGBA32F, so nothing is clamped or rounded between passes.

Granularity: object only — one coefficient vector per draw is what the blend constant of a fixed-function pass
can carry; per-vertex or per-pixel weights need a programmable pass (:mod:`.packed`, :mod:`.single`).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from strata.core.colour import YUV_TO_RGB
from strata.model.dynamic_model import DynamicModel, channel_planes
from strata.render.gpu.base import SurfacePasses, View
from strata.render.gpu.context import Limits, require_texture, set_uniforms
from strata.render.sampling import channel_uv_scale
from strata.render.scene import Granularity, SceneObject, object_direction


@dataclass(frozen=True, eq=False)
class _Plane:
    channel: int
    index: int  # 0 the mean, p ≥ 1 basis image p − 1 of the channel
    positive: moderngl.Texture | None
    negative: moderngl.Texture | None
    uv_scale: np.ndarray


def check(limits: Limits, model: DynamicModel, granularity: Granularity) -> None:
    for c, ch in enumerate(model.texture.channels):
        require_texture("blend", limits, ch.mean.shape, f"the {'YUV'[c]} planes")


def _upload(r: SurfacePasses, model: DynamicModel) -> list[_Plane]:
    out = []
    for c, planes in enumerate(channel_planes(model.texture)):
        for p, plane in enumerate(planes):
            q = plane[..., None] * YUV_TO_RGB[:, c].astype(np.float32)
            halves = []
            for half in (np.maximum(q, 0.0), np.maximum(-q, 0.0)):
                keep = half.any() or (c == 0 and p == 0 and not halves)  # the first pass is always drawn
                halves.append(r.cache.texture(half.astype(np.float32)) if keep else None)
            out.append(_Plane(c, p, *halves, channel_uv_scale(model, c)))
    return out


def draw(r: SurfacePasses, view: View, obj: SceneObject, granularity: Granularity) -> None:
    model = obj.model
    planes = r.cache.get(model, "blend", lambda: _upload(r, model))
    y = model.coefficient_table(object_direction(obj, view.scene, view.camera))[0]
    start = np.cumsum([0, *model.basis_counts])
    prog = r.program("surface.vert", "blend.frag")
    vao = r.mesh_vao(prog, obj.mesh)
    set_uniforms(prog, **view.object_uniforms(obj), plane=0)
    first = True
    for plane in planes:
        w = 1.0 if plane.index == 0 else float(y[start[plane.channel] + plane.index - 1])
        for tex, sign in ((plane.positive, 1.0), (plane.negative, -1.0)):
            if tex is None or (w == 0 and not first):
                continue
            if first:
                r.first_pass()
                first = False
            else:
                r.additive_pass(moderngl.FUNC_ADD if sign * w > 0 else moderngl.FUNC_REVERSE_SUBTRACT)
            tex.use(0)
            set_uniforms(prog, uv_scale=plane.uv_scale, weight=abs(w))
            vao.render()
