"""The single-pass technique: planes in texture arrays and the coefficient table sampled in the shader (thesis §4.5.3).

Each channel's planes (the mean, then the basis images; float32) are the layers of one texture array at the
channel's resolution, sampled at uv ⊙ channel_uv_scale; the fragment computes
t_c = plane_c,0 + Σ_p y_c,p plane_c,p and YUV → RGB in one pass. The coefficient table (R×R×k) is an RGBA32F
texture array of ⌈k/4⌉ layers, texel (i, j) at x = i (along u), y = j (along v). The shader encodes the
direction exactly as :mod:`strata.model.octahedral` and samples at t = (uv + 1)/2 with LINEAR filtering:

* hemisphere: the R×R table with CLAMP_TO_EDGE, which is :func:`~strata.model.direction_lut.lookup`'s clip
  of the texel position to [0, R − 1];
* sphere: the (R + 2)² table padded across the map's fold, at s = (tR + 1)/(R + 2), which is lookup's
  texel position shifted by the one-texel border (it never reaches the clamp).

Granularities (§4.4): ``object`` — the table at the bounding-box direction (a uniform), ``vertex`` — sampled
in the vertex shader, the ⌈k/4⌉ vec4 coefficients interpolated as varyings (bounded by
GL_MAX_VERTEX_OUTPUT_COMPONENTS), ``pixel`` — from the interpolated model-frame position and the model-frame
camera centre (view) or the model-frame light (light), per fragment.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strata.model.dynamic_model import DynamicModel
from strata.render.gpu.base import (
    INSTANCE_FLOATS,
    SurfacePasses,
    View,
    coefficient_layers,
    dynamic_texture_defines,
)
from strata.render.gpu.context import Limits, column_major, require, require_texture, set_uniforms
from strata.render.scene import Granularity, SceneObject, object_direction

SAMPLERS = 4  # three plane arrays and the table
VERTEX_FIXED_COMPONENTS = 12  # v_uv, v_camz and v_model, each counted as a whole slot


def vertex_components(model: DynamicModel) -> int:
    """Output components the vertex shader needs at vertex granularity."""
    return 4 * coefficient_layers(model) + VERTEX_FIXED_COMPONENTS


def check(limits: Limits, model: DynamicModel, granularity: Granularity) -> None:
    for c, ch in enumerate(model.texture.channels):
        require_texture("single", limits, ch.mean.shape, f"the {'YUV'[c]} planes")
        require("single", "GL_MAX_ARRAY_TEXTURE_LAYERS", 1 + len(ch.basis), limits.max_array_texture_layers,
                f"the {'YUV'[c]} planes")
    if model.lut is not None:
        require_texture("single", limits, (model.lut.resolution + 2,) * 2, "the coefficient table")
        require("single", "GL_MAX_ARRAY_TEXTURE_LAYERS", coefficient_layers(model), limits.max_array_texture_layers,
                "the coefficient table")
    require("single", "GL_MAX_TEXTURE_IMAGE_UNITS", SAMPLERS, limits.max_texture_image_units, "one pass")
    if granularity == "vertex":
        require("single", "GL_MAX_VERTEX_TEXTURE_IMAGE_UNITS", 1, limits.max_vertex_texture_image_units,
                "the table lookup in the vertex shader")
        need = vertex_components(model)
        require("single", "GL_MAX_VERTEX_OUTPUT_COMPONENTS", need, limits.max_vertex_output_components,
                f"per-vertex interpolation of {sum(model.basis_counts)} coefficients")
        require("single", "GL_MAX_FRAGMENT_INPUT_COMPONENTS", need, limits.max_fragment_input_components,
                f"per-vertex interpolation of {sum(model.basis_counts)} coefficients")


def _program(r: SurfacePasses, model: DynamicModel, granularity: Granularity, instanced: bool):
    defines = {"GRANULARITY": ("object", "vertex", "pixel").index(granularity), **dynamic_texture_defines(model)}
    if instanced:
        defines["INSTANCED"] = 1
    prog = r.program("single.vert", "single.frag", defines)
    r.dynamic_texture(model, prog)
    return prog


def _directions(view: View, obj: SceneObject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The object's model-frame camera centre, first light (0 without one) and object-granularity direction."""
    scene, camera = view.scene, view.camera
    light = obj.to_model_direction(scene.lights[0].direction) if scene.lights else np.zeros(3)
    return obj.to_model_point(camera.centre), light, object_direction(obj, scene, camera)


def draw(r: SurfacePasses, view: View, obj: SceneObject, granularity: Granularity) -> None:
    prog = _program(r, obj.model, granularity, False)
    eye, light, direction = _directions(view, obj)
    set_uniforms(prog, **view.object_uniforms(obj), object_dir=direction, eye_model=eye, light_model=light)
    r.first_pass()
    r.mesh_vao(prog, obj.mesh).render()


def draw_instances(r: SurfacePasses, view: View, objects: Sequence[SceneObject], granularity: Granularity) -> None:
    """Objects sharing one model (the same DynamicModel, hence mesh) in one instanced draw call: the model's
    textures, table and vertex buffers are bound once; each instance's model → camera matrix and model-frame
    eye, light and object direction are one row of a per-instance attribute buffer (``transform.glsl``). The
    shader computes what :func:`draw` computes per object, so the pixels are the same."""
    model = objects[0].model
    prog = _program(r, model, granularity, True)
    rows = np.empty((len(objects), INSTANCE_FLOATS), np.float32)
    for row, obj in zip(rows, objects, strict=True):
        row[:16] = np.ravel(view.object_uniforms(obj)["model_view"])
        row[16:] = np.concatenate(_directions(view, obj))
    set_uniforms(prog, proj=column_major(view.proj))
    r.first_pass()
    r.instanced_vao(prog, model.mesh, rows).render(instances=len(objects))
