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

from strata.core.mesh import TriangleMesh
from strata.model.dynamic_model import DynamicModel
from strata.render.gpu.base import (
    SurfacePasses,
    View,
    coefficient_layers,
    dynamic_texture_defines,
)
from strata.render.gpu.context import Limits, column_major, require, require_texture, set_uniforms
from strata.render.scene import Granularity, SceneObject, transforms_and_scales

SAMPLERS = 4  # three plane arrays and the table (the deferred resolve's surface record takes unit SAMPLERS)
EMPTY_SURFACE = -1.0e30  # the surface record's u where no instance was drawn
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
    require("single", "GL_MAX_TEXTURE_IMAGE_UNITS", SAMPLERS + 1, limits.max_texture_image_units,
            "one pass and the deferred resolve's surface record")
    if granularity == "vertex":
        require("single", "GL_MAX_VERTEX_TEXTURE_IMAGE_UNITS", 1, limits.max_vertex_texture_image_units,
                "the table lookup in the vertex shader")
        need = vertex_components(model)
        require("single", "GL_MAX_VERTEX_OUTPUT_COMPONENTS", need, limits.max_vertex_output_components,
                f"per-vertex interpolation of {sum(model.basis_counts)} coefficients")
        require("single", "GL_MAX_FRAGMENT_INPUT_COMPONENTS", need, limits.max_fragment_input_components,
                f"per-vertex interpolation of {sum(model.basis_counts)} coefficients")


def _program(r: SurfacePasses, model: DynamicModel, granularity: Granularity, instanced: bool,
             geometry_pass: bool = False):
    defines = {"GRANULARITY": ("object", "vertex", "pixel").index(granularity), **dynamic_texture_defines(model)}
    if instanced:
        defines["INSTANCED"] = 1
    if geometry_pass:
        defines["GEOMETRY_PASS"] = 1
    prog = r.program("single.vert", "single.frag", defines)
    if geometry_pass:  # it computes the table coordinate but samples nothing
        set_uniforms(prog, lut_res=0 if model.lut is None else model.lut.resolution)
    else:
        r.dynamic_texture(model, prog)
    return prog


def instance_rows(view: View, objects: Sequence[SceneObject]) -> np.ndarray:
    """Per object of one model, its ``INSTANCE_FLOATS`` float32 values (``transform.glsl``'s per-instance
    attributes, or :func:`draw`'s uniforms): model → camera (column-major), then the model-frame camera centre,
    first light (0 without one) and object-granularity direction (scene.py's ``to_model_point``,
    ``to_model_direction`` and ``object_direction``, for all objects at once)."""
    scene, camera = view.scene, view.camera
    m, s = transforms_and_scales(objects)
    rotation = m[:, :3, :3] / s[:, None, None]
    world_to_camera = np.eye(4)
    world_to_camera[:3, :3], world_to_camera[:3, 3] = camera.R, camera.t
    eye = np.einsum("kji,kj->ki", rotation, camera.centre - m[:, :3, 3]) / s[:, None]
    light = np.zeros_like(eye)
    if scene.lights:
        light = np.einsum("kji,j->ki", rotation, np.asarray(scene.lights[0].direction, np.float64))
        light /= np.linalg.norm(light, axis=1, keepdims=True)
    if objects[0].model.parameter == "light":
        direction = light
    else:
        lo, hi = objects[0].mesh.bounds()
        direction = eye - (lo.astype(np.float64) + hi) / 2.0
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    model_view = np.transpose(world_to_camera @ m, (0, 2, 1)).reshape(-1, 16)  # column-major
    return np.concatenate([model_view, eye, light, direction], axis=1).astype(np.float32)


def draw(r: SurfacePasses, view: View, obj: SceneObject, granularity: Granularity,
         mesh: TriangleMesh | None = None) -> None:
    """One object; ``mesh``: a level of detail of its model's mesh to draw instead (the same atlas)."""
    prog = _program(r, obj.model, granularity, False)
    row = instance_rows(view, [obj])[0]
    set_uniforms(prog, model_view=row[:16], proj=column_major(view.proj), eye_model=row[16:19],
                 light_model=row[19:22], object_dir=row[22:])
    r.first_pass()
    r.mesh_vao(prog, obj.mesh if mesh is None else mesh).render()


def draw_instances(r: SurfacePasses, view: View, objects: Sequence[SceneObject], granularity: Granularity,
                   mesh: TriangleMesh | None = None) -> None:
    """Objects sharing one model (the same DynamicModel, hence mesh) in one instanced draw call: the model's
    textures, table and vertex buffers are bound once; each instance's model → camera matrix and model-frame
    eye, light and object direction are one row of a per-instance attribute buffer (``transform.glsl``). The
    shader computes what :func:`draw` computes per object, so the pixels are the same. ``mesh``: as
    :func:`draw`'s.

    At object and pixel granularity the shading is deferred: the instances' geometry pass writes each pixel's
    texture and table coordinates (cheap), then one full-screen pass evaluates the dynamic texture once per pixel
    the instances won. Drawn small, instances are mostly triangles of a pixel or two, and a rasterizer shades
    such triangles in whole pixel blocks, so the forward pass's tens of texture reads per fragment would run for
    several times the pixels shown (on llvmpipe, 4×4 blocks)."""
    model = objects[0].model
    deferred = granularity != "vertex"
    prog = _program(r, model, granularity, True, deferred)
    set_uniforms(prog, proj=column_major(view.proj))
    r.first_pass()
    target = r.target
    if deferred:
        target.surface_only.clear(EMPTY_SURFACE, 0.0, 0.0, 0.0)
        target.geometry.use()
    r.instanced_vao(prog, model.mesh if mesh is None else mesh, instance_rows(view, objects)).render(
        instances=len(objects))
    if deferred:
        _resolve(r, model)


def _resolve(r: SurfacePasses, model: DynamicModel) -> None:
    """Deferred shading's second pass (``single_resolve.frag``): colour only, where the geometry pass drew."""
    prog = r.program("encode.vert", "single_resolve.frag",
                     {"FAR": 1, "EMPTY": EMPTY_SURFACE / 2, **dynamic_texture_defines(model)})
    r.dynamic_texture(model, prog)
    r.target.surface.use(SAMPLERS)
    set_uniforms(prog, surface=SAMPLERS)
    colour = r.target.colour_only
    colour.depth_mask = False
    r.ctx.depth_func = ">"  # the far-plane triangle passes where anything was drawn, nowhere else
    colour.use()
    r.cache.get(prog, "vao", lambda: r.cache.vertex_array(prog, [])).render(vertices=3)
    colour.depth_mask = True
    r.ctx.depth_func = "<"
