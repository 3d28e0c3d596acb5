"""The GPU surface renderer: offscreen frames and window drawing of a scene with one of the §4.5 techniques.

The projection, the frame's attachments and the pass states are :mod:`.base`'s. Both windings are drawn (no
culling): the mirrored y turns GL's winding around anyway, and the CPU reference draws both. Near and far
come from the scene's bounding box in camera space with a 5 % margin (near at least 10⁻⁴ far). Depth is the
exact camera z, interpolated perspective-correctly as a varying and written to an R32F attachment (0 = empty,
read back as +∞).

Ordinary objects are drawn first with the Phong program (:mod:`.material`), then each dynamic-textured
object with the technique, found by name in :mod:`strata.render.techniques` (:mod:`.blend`, :mod:`.packed`,
:mod:`.single`). For a window, :meth:`GpuRenderer.draw` encodes the frame to sRGB and flips it in its
output pass; :meth:`GpuRenderer.present` does the same for a frame computed elsewhere (the CPU reference, a
composite with displaced objects).
"""

from __future__ import annotations

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.detail_levels import detail_levels, projected_error
from strata.render.frame import Frame
from strata.render.gpu import material
from strata.render.gpu.base import SurfacePasses, View, clip_matrix, depth_range
from strata.render.gpu.context import set_uniforms
from strata.render.scene import (
    GRANULARITIES,
    Granularity,
    Scene,
    SceneObject,
    bounding_spheres,
    transforms_and_scales,
)
from strata.render.techniques import names, technique

TECHNIQUES: tuple[str, ...] = tuple(n for n in names("surface") if technique(n).gpu and n != "raster")


class GpuRenderer(SurfacePasses):
    """Renders scenes with the techniques of thesis §4.5 on a moderngl context (its own EGL one by default).

    ``max_texture_units`` caps the texture units the packed technique uses per pass (to exercise or measure
    its multi-pass path); by default it uses all GL_MAX_TEXTURE_IMAGE_UNITS. With ``instancing`` (the default)
    a technique that can (``single``) draws the objects sharing one model in one instanced call
    (:func:`instance_groups`); without it, each object is its own draw call with its own uniforms.

    ``detail`` (pixels; None: off) lets that technique draw each dynamic-textured object with the coarsest of
    its mesh's levels of detail (:mod:`strata.model.detail_levels`, made once per mesh) whose error, projected
    at the object's nearest depth, is at most that many pixels; interactive viewers use
    :data:`strata.render.frame_renderer.VIEWER_DETAIL`, renders that are compared with the CPU reference the full mesh.
    """

    def __init__(self, ctx: moderngl.Context | None = None, *, max_texture_units: int | None = None,
                 instancing: bool = True, detail: float | None = None):
        super().__init__(ctx, max_texture_units=max_texture_units)
        if detail is not None and not detail > 0:
            raise InputError("renderer", "detail", f"expected a positive number of pixels or None, got {detail!r}")
        self.instancing = instancing
        self.detail = detail
        self._encode_vao: moderngl.VertexArray | None = None

    def supports(self, scene: Scene, name: str, granularity: Granularity) -> None:
        """Raise :class:`UnsupportedTechnique` (a GL limit) or :class:`InputError` (a technique or granularity it
        does not do) unless the scene can be drawn so."""
        if name not in TECHNIQUES:
            raise InputError("technique", "technique", f"expected one of {TECHNIQUES}, got {name!r}")
        if granularity not in GRANULARITIES:
            raise InputError(name, "granularity", f"expected one of {GRANULARITIES}, got {granularity!r}")
        entry = technique(name)
        if granularity not in entry.granularities:
            raise InputError(name, "granularity", f"the {name} technique does granularity "
                             f"{' or '.join(entry.granularities)}, not {granularity!r}")
        module = entry.implementation()
        models = {}
        for obj in scene.objects:
            if obj.model is None:
                material.check(self.limits, obj, scene)
            else:
                models[id(obj.model)] = obj.model
        for model in models.values():  # once per model, however many objects show it
            module.check(self.limits, model, granularity)

    def render(self, scene: Scene, camera: Camera, name: str, granularity: Granularity = "object") -> Frame:
        """The scene as ``camera`` sees it: linear RGB colour (background where empty) and camera z (+∞ empty)."""
        target = self._draw_offscreen(scene, camera, name, granularity)
        h, w = camera.height, camera.width
        colour = np.frombuffer(target.colour.read(), np.float32).reshape(h, w, 4)[..., :3].copy()
        z = np.frombuffer(target.z.read(), np.float32).reshape(h, w).copy()
        z[~(z > 0)] = np.inf
        return Frame(colour, z)

    def draw(self, scene: Scene, camera: Camera, name: str, granularity: Granularity,
             framebuffer: moderngl.Framebuffer) -> None:
        """Draw into ``framebuffer`` (a window): sRGB-encoded 8-bit colour, image row 0 at the window's top."""
        self._encode(self._draw_offscreen(scene, camera, name, granularity).colour, framebuffer)

    def present(self, frame: Frame, framebuffer: moderngl.Framebuffer) -> None:
        """Draw an already rendered ``frame`` into ``framebuffer`` as :meth:`draw` does."""
        self.make_current()
        h, w = frame.colour.shape[:2]
        rgba = np.concatenate([frame.colour, np.ones((h, w, 1), np.float32)], axis=-1)
        target = self.target_of(w, h)
        target.colour.write(np.ascontiguousarray(rgba, np.float32).tobytes())
        self._encode(target.colour, framebuffer)

    def _encode(self, colour: moderngl.Texture, framebuffer: moderngl.Framebuffer) -> None:
        prog = self.program("encode.vert", "encode.frag")
        if self._encode_vao is None:
            self._encode_vao = self.cache.vertex_array(prog, [])
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        framebuffer.use()
        x, y, w, h = framebuffer.viewport
        self.ctx.viewport = (x, y, w, h)
        colour.use(0)
        set_uniforms(prog, image=0, size=np.array([w, h], np.float32))
        self._encode_vao.render(moderngl.TRIANGLES, vertices=3)

    def _draw_offscreen(self, scene: Scene, camera: Camera, name: str, granularity: Granularity):
        self.make_current()
        scene.validated()
        camera.validated("camera")
        self.supports(scene, name, granularity)
        self.cache.collect()
        target = self.target_of(camera.width, camera.height)
        bg = scene.background
        target.z_only.clear(0.0, 0.0, 0.0, 0.0)
        target.colour_only.depth_mask = True
        target.colour_only.clear(bg[0], bg[1], bg[2], 0.0, depth=1.0)
        view = View(scene, camera, clip_matrix(camera, *depth_range(scene, camera)))
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for obj in scene.objects:
            if obj.model is None:
                material.draw(self, view, obj)
        module = technique(name).implementation()
        levels = self.detail is not None and hasattr(module, "draw_instances")  # the single technique's
        instanced = self.instancing and hasattr(module, "draw_instances")
        for group in instance_groups(scene) if instanced else ([o] for o in scene.objects if o.model is not None):
            for mesh, members in self.by_level_of_detail(view, group) if levels else [(None, group)]:
                extra = {} if mesh is None else {"mesh": mesh}
                if len(members) > 1:
                    module.draw_instances(self, view, members, granularity, **extra)
                else:
                    module.draw(self, view, members[0], granularity, **extra)
        self.ctx.disable(moderngl.BLEND)
        return target

    def by_level_of_detail(self, view: View, group: list[SceneObject]
                           ) -> list[tuple[TriangleMesh | None, list[SceneObject]]]:
        """``group`` (objects of one model) split by the level of detail each is drawn with (class docstring;
        None: the full mesh). The nearest point of an object's bounding sphere is at camera depth
        z = z_centre − s·radius, and level ℓ is off by f·s·ε_ℓ / z pixels (f the larger focal length); an object
        across the camera's plane gets the full mesh."""
        mesh = group[0].model.mesh
        if group[0].displacement is not None:  # a three-tier object: its mesh is the displacement's base
            return [(None, group)]
        levels = self.cache.get(mesh, "detail levels", lambda: detail_levels(mesh))
        _, s = transforms_and_scales(group)
        centre, radius = bounding_spheres(group)
        camera = view.camera
        z = centre @ camera.R[2] + camera.t[2] - radius
        focal = max(camera.K[0, 0], camera.K[1, 1])
        errors = np.array([level.error for level in levels])
        with np.errstate(divide="ignore", invalid="ignore"):
            fits = (projected_error(errors[None], focal, s[:, None], z[:, None]) <= self.detail) & (z[:, None] > 0)
        choice = np.where(fits.any(axis=1), len(levels) - 1 - np.argmax(fits[:, ::-1], axis=1), 0)
        return [(None if i == 0 else levels[i].mesh, [group[j] for j in np.flatnonzero(choice == i)])
                for i in np.unique(choice)]


def instance_groups(scene: Scene) -> list[list[SceneObject]]:
    """The scene's dynamic-textured objects grouped by model (the same DynamicModel object, so the same mesh,
    textures and table), in the order of each model's first object. Drawing order within a technique's single
    pass does not change the picture: depth testing picks the nearest fragment whatever the order (equal depths
    aside, which two separate objects do not produce)."""
    groups: dict[int, list[SceneObject]] = {}
    for obj in scene.objects:
        if obj.model is not None:
            groups.setdefault(id(obj.model), []).append(obj)
    return list(groups.values())
