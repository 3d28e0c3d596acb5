"""Ordinary materials on the GPU: ambient, Lambert and Phong shading under distant lights (thesis §2.1.3).

Per fragment, in linear RGB, with ρ the albedo (colour × the texture at the UV, LINEAR/CLAMP_TO_EDGE as the
CPU samples it), n the interpolated normal rotated to the world and normalized, v the unit vector toward the
camera, r_j = 2(n·l_j)n − l_j:

    I = k_a I_a ρ + Σ_j I_j [ k_d ρ max(n·l_j, 0) + k_s max(r_j·v, 0)^α · [n·l_j > 0] ],

the equation of :mod:`strata.render.scene`, evaluated as :func:`strata.render.software.render` does. Every
technique draws ordinary objects with this one program in a single pass.
"""

from __future__ import annotations

import numpy as np

from strata.core.errors import InputError
from strata.render.gpu.base import SurfacePasses, View
from strata.render.gpu.context import Limits, require_texture, set_uniforms
from strata.render.scene import Scene, SceneObject

MAX_LIGHTS = 8  # the uniform arrays' size


def check(limits: Limits, obj: SceneObject, scene: Scene) -> None:
    if len(scene.lights) > MAX_LIGHTS:
        raise InputError("scene", "lights", f"the GPU renderer shades at most {MAX_LIGHTS} lights, got "
                         f"{len(scene.lights)}")
    if obj.material.texture is not None:
        require_texture("material", limits, np.shape(obj.material.texture), f"the texture of {obj.name or 'an object'}")


def draw(r: SurfacePasses, view: View, obj: SceneObject) -> None:
    """Draw one ordinary object in one pass."""
    mat, scene = obj.material, view.scene
    prog = r.program("surface.vert", "material.frag", {"MAX_LIGHTS": MAX_LIGHTS})
    r.first_pass()
    lights = np.zeros((MAX_LIGHTS, 3), np.float32)
    colours = np.zeros((MAX_LIGHTS, 3), np.float32)
    for j, light in enumerate(scene.lights):
        lights[j], colours[j] = light.direction, light.colour
    if mat.texture is not None:
        tex = r.cache.get(mat, "texture", lambda: r.cache.texture(np.asarray(mat.texture, np.float32)))
        tex.use(0)
    set_uniforms(prog, **view.object_uniforms(obj), colour=mat.colour, textured=int(mat.texture is not None),
                 albedo_map=0, k_ambient=mat.ambient, k_diffuse=mat.diffuse, k_specular=mat.specular,
                 shininess=mat.shininess, ambient=scene.ambient, eye=view.camera.centre,
                 n_lights=len(scene.lights), light_dir=lights, light_colour=colours)
    r.mesh_vao(prog, obj.mesh).render()
