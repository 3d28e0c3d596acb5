"""The packed technique: the 8-bit planes as stored, four per RGBA8 texture, in programmable passes (thesis §4.5.2).

Each channel's planes (the mean, then the basis images) are packed as the file stores them
(:func:`strata.model.dynamic_texture.quantize_basis`): signed codes q ∈ [−127, 127] held as q + 128 in the
8 bits of one texture component, four planes per RGBA8 texture, value = scale·q + bias per plane. LINEAR
filtering of the codes is filtering of q (the map is affine), so per texture and fragment

    Σ_p y_p (scale_p q_p + bias_p) = a·q + b,   a = y ⊙ scale,  b = y · bias   (y = 1 for the mean),

and the pass adds col_c (a·q + b) to the RGB framebuffer (col_c: the channel's column of YUV → RGB). A pass
binds as many textures as GL_MAX_TEXTURE_IMAGE_UNITS allows; the first pass replaces colour and writes
depth, the others add (GL_FUNC_ADD, depth LEQUAL, no depth writes) into the RGBA32F framebuffer.

Granularities. ``object``: a and b are uniforms. ``vertex``: the coefficients at every vertex are looked up on
the CPU each frame and read by the vertex shader from a storage buffer at ``gl_VertexID``; a and b become
varyings (interpolating a = y ⊙ scale is interpolating y). That costs 8 output components per texture
(a vec4 and b padded to a slot), so the textures per pass are also capped by GL_MAX_VERTEX_OUTPUT_COMPONENTS.
``pixel`` needs the table on the GPU, which is :mod:`.single`.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from strata.core.colour import YUV_TO_RGB
from strata.model.dynamic_model import DynamicModel, channel_planes
from strata.model.dynamic_texture import quantize_basis
from strata.render.gpu.base import SurfacePasses, View
from strata.render.gpu.context import Limits, require, require_texture, set_uniforms
from strata.render.sampling import channel_uv_scale
from strata.render.scene import Granularity, SceneObject, model_direction, object_direction

MEAN, PADDING = -1, -2  # plane_index codes for the mean (weight 1) and an unused component (weight 0)
VERTEX_SLOT_COMPONENTS = 8  # varyings per texture at vertex granularity: a (vec4) and b (padded to a vec4)
VERTEX_FIXED_COMPONENTS = 8  # v_uv and v_camz


@dataclass(frozen=True, eq=False)
class _Slot:
    """One RGBA8 texture: its channel, the coefficient index of each of its 4 planes, scale and bias."""

    texture: moderngl.Texture
    channel: int
    index: np.ndarray  # (4,) int
    scale: np.ndarray  # (4,)
    bias: np.ndarray  # (4,)
    uv_scale: np.ndarray


def textures_per_pass(limits: Limits, granularity: Granularity) -> int:
    n = limits.max_texture_image_units
    if granularity == "vertex":
        outputs = min(limits.max_vertex_output_components, limits.max_fragment_input_components)
        n = min(n, (outputs - VERTEX_FIXED_COMPONENTS) // VERTEX_SLOT_COMPONENTS)
    return n


def textures(model: DynamicModel) -> int:
    """RGBA8 textures the model's planes fill: ⌈(1 + k_c)/4⌉ per channel."""
    return sum(-(-(1 + k) // 4) for k in model.basis_counts)


def passes(limits: Limits, model: DynamicModel, granularity: Granularity) -> int:
    """Passes a draw of the model takes."""
    per_vertex = granularity == "vertex" and sum(model.basis_counts) > 0
    return -(-textures(model) // textures_per_pass(limits, granularity if per_vertex else "object"))


def check(limits: Limits, model: DynamicModel, granularity: Granularity) -> None:
    for c, ch in enumerate(model.texture.channels):
        require_texture("packed", limits, ch.mean.shape, f"the {'YUV'[c]} planes")
    require("packed", "GL_MAX_TEXTURE_IMAGE_UNITS", 1, limits.max_texture_image_units, "a pass")
    if granularity == "vertex":
        require("packed", "GL_MAX_VERTEX_OUTPUT_COMPONENTS", VERTEX_FIXED_COMPONENTS + VERTEX_SLOT_COMPONENTS,
                min(limits.max_vertex_output_components, limits.max_fragment_input_components),
                "per-vertex weights of one texture")


def _upload(r: SurfacePasses, model: DynamicModel) -> list[_Slot]:
    slots = []
    start = np.cumsum([0, *model.basis_counts])
    for c, planes in enumerate(channel_planes(model.texture)):
        packed = quantize_basis(planes)
        index = np.array([MEAN, *range(start[c], start[c + 1])])
        for s in range(0, len(planes), 4):
            n = min(4, len(planes) - s)
            codes = np.full((*planes.shape[1:], 4), 128, np.uint8)
            codes[..., :n] = np.moveaxis(packed.data[s:s + n].astype(np.int16) + 128, 0, -1)
            pad = 4 - n
            slots.append(_Slot(r.cache.texture(codes), c, np.r_[index[s:s + n], np.full(pad, PADDING)],
                               np.r_[packed.scale[s:s + n], np.zeros(pad)], np.r_[packed.bias[s:s + n], np.zeros(pad)],
                               channel_uv_scale(model, c)))
    return slots


def draw(r: SurfacePasses, view: View, obj: SceneObject, granularity: Granularity) -> None:
    model = obj.model
    slots = r.cache.get(model, "packed", lambda: _upload(r, model))
    k = sum(model.basis_counts)
    per_vertex = granularity == "vertex" and k > 0  # with no coefficients every granularity is the same
    n = min(textures_per_pass(r.limits, granularity if per_vertex else "object"), len(slots))
    defines = {"SLOTS": n, "PER_VERTEX": int(per_vertex)}
    prog = r.program("packed.vert" if per_vertex else "surface.vert", "packed.frag", defines)
    vao = r.mesh_vao(prog, obj.mesh)
    set_uniforms(prog, **view.object_uniforms(obj), planes=np.arange(n))
    if per_vertex:
        y = model.coefficient_table(model_direction(obj, view.scene, view.camera, model.mesh.positions))
        ssbo = r.cache.get(model, "packed-coefficients", lambda: r.cache.buffer(reserve=y.nbytes))
        ssbo.write(np.ascontiguousarray(y, np.float32).tobytes())  # per-frame data: a write, not a new buffer
        ssbo.bind_to_storage_buffer(0)
        set_uniforms(prog, k_total=k)
    else:
        y = model.coefficient_table(object_direction(obj, view.scene, view.camera))[0]
        y = np.r_[y, 0.0, 1.0]  # index MEAN (−1) reads 1, PADDING (−2) reads 0
    for first in range(0, len(slots), n):
        group = slots[first:first + n]
        (r.first_pass if first == 0 else r.additive_pass)()
        for unit in range(n):
            group[min(unit, len(group) - 1)].texture.use(unit)  # unused units repeat a bound texture, weight 0
        used = np.arange(n) < len(group)
        pick = [group[min(i, len(group) - 1)] for i in range(n)]
        rgb_of = np.array([YUV_TO_RGB[:, s.channel] for s in pick]) * used[:, None]
        index = np.array([s.index for s in pick])
        scale = np.array([s.scale for s in pick])
        bias = np.array([s.bias for s in pick])
        set_uniforms(prog, uv_scale=np.array([s.uv_scale for s in pick]), rgb_of=rgb_of)
        if per_vertex:
            set_uniforms(prog, plane_index=index, plane_scale=scale, plane_bias=bias)
        else:
            w = y[index]
            set_uniforms(prog, a=w * scale, b=(w * bias).sum(axis=1))
        vao.render()
