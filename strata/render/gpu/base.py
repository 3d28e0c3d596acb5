"""The base every GPU class stands on: one GL context, its resource cache, linked programs and offscreen
targets (thesis §4.5, §5.2.2), so the surface renderer and the displacement casters can share one context.

:class:`GpuBase` owns the context (a headless EGL one of its own by default, or one it is given — a window's,
or another GPU class's) and releases everything it made. :class:`SurfacePasses` adds what the surface
techniques (:mod:`.blend`, :mod:`.packed`, :mod:`.single`, :mod:`.material`) draw with: the frame's
attachments, the mesh vertex arrays and the first / additive pass states. The techniques depend on these two
classes only; :class:`~strata.render.gpu.renderer.GpuRenderer` looks them up by name.

**Projection.** Camera coordinates are OpenCV's (x right, y down, z forward) and pixel centres are integers
(:mod:`strata.core.camera`). The clip matrix maps pixel u = (f_x x + s y)/z + c_x to window x = u + ½
(the centre of window pixel u), and likewise v to window y = v + ½, so framebuffer row 0 is image row 0 and
an offscreen read-back needs no flip:

    P = [[2f_x/W, 2s/W,   (2c_x + 1)/W − 1, 0],
         [0,      2f_y/H, (2c_y + 1)/H − 1, 0],
         [0,      0,      (f + n)/(f − n),  −2fn/(f − n)],
         [0,      0,      1,                0]],

with w_clip = z.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.core.colour import YUV_TO_RGB
from strata.core.mesh import TriangleMesh
from strata.model.direction_lut import padded_sphere_table
from strata.model.dynamic_model import DynamicModel, channel_planes
from strata.render.gpu.context import (
    FloatTarget,
    Limits,
    ResourceCache,
    column_major,
    create_context,
    set_uniforms,
    shader_source,
)
from strata.render.sampling import channel_uv_scale
from strata.render.scene import Scene, SceneObject, bounding_spheres

_ATTRIBUTES = (("in_position", "3f"), ("in_uv", "2f"), ("in_normal", "3f"))  # interleaved, float32
# per instance (transform.glsl's INSTANCED): model → camera (column-major), then model-frame eye, light, direction
_INSTANCE_ATTRIBUTES = (("in_model_view", "16f"), ("in_eye_model", "3f"), ("in_light_model", "3f"),
                        ("in_object_dir", "3f"))
INSTANCE_FLOATS = 25


def _layout(program: moderngl.Program, attributes: tuple) -> tuple[str, ...]:
    """moderngl's buffer format for interleaved ``attributes`` and the names ``program`` uses: attributes a
    program does not use are linked away, so their bytes become padding ("12x": 12 bytes)."""
    used = [name for name, _ in attributes if program.get(name, None) is not None]
    layout = " ".join(fmt if name in used else f"{4 * int(fmt[:-1])}x" for name, fmt in attributes)
    return (layout, *used)


def coefficient_layers(model: DynamicModel) -> int:
    """Layers of 4 coefficients the shaders' table holds (NV ≥ 1)."""
    return max(1, -(-sum(model.basis_counts) // 4))


def dynamic_texture_defines(model: DynamicModel) -> dict[str, int]:
    """The defines of ``dynamic_texture.glsl`` and ``lut.glsl`` for ``model``."""
    ky, ku, kv = model.basis_counts
    sphere = model.lut is not None and model.lut.domain == "sphere"
    return {"KY": ky, "KU": ku, "KV": kv, "K": ky + ku + kv, "NV": coefficient_layers(model),
            "VIEW": int(model.parameter == "view"), "SPHERE": int(sphere)}


def clip_matrix(camera: Camera, near: float, far: float) -> np.ndarray:
    """The 4×4 camera → clip matrix of the module docstring."""
    K, w, h = camera.K, camera.width, camera.height
    return np.array([
        [2 * K[0, 0] / w, 2 * K[0, 1] / w, (2 * K[0, 2] + 1) / w - 1, 0.0],
        [0.0, 2 * K[1, 1] / h, (2 * K[1, 2] + 1) / h - 1, 0.0],
        [0.0, 0.0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, 1.0, 0.0]])


def depth_range(scene: Scene, camera: Camera) -> tuple[float, float]:
    """(near, far) around the objects' bounding spheres (:func:`~strata.render.scene.bounding_spheres`) in camera
    space, with a 5 % margin. Spheres rather than the vertices: a hundred objects cost
    one small matrix product, not a transform of every vertex each frame; the camera z is exact either way."""
    centre, radius = bounding_spheres(scene.objects)
    z_centre = centre @ camera.R[2] + camera.t[2]
    z = np.concatenate([z_centre - radius, z_centre + radius])
    span = max(z.max() - z.min(), 1e-6)
    far = max(z.max() + 0.05 * span, 1e-3)
    return max(z.min() - 0.05 * span, 1e-4 * far), far


@dataclass(frozen=True, eq=False)
class View:
    """What every object's draw needs: the scene, the camera and its clip matrix."""

    scene: Scene
    camera: Camera
    proj: np.ndarray

    def object_uniforms(self, obj: SceneObject) -> dict[str, np.ndarray]:
        view = np.eye(4)
        view[:3, :3], view[:3, 3] = self.camera.R, self.camera.t
        return {"model_view": column_major(view @ obj.transform), "proj": column_major(self.proj),
                "model": column_major(obj.transform)}


class GpuBase:
    """A GL context (its own headless EGL one when ``ctx`` is None), its limits, resource cache, programs and
    float targets; :meth:`release` frees them all (and the context, if this made it)."""

    def __init__(self, ctx: moderngl.Context | None = None, *, max_texture_units: int | None = None):
        self._own = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self.limits = Limits.of(self.ctx, max_texture_units)
        self.cache = ResourceCache(self.ctx)
        self._programs: dict[tuple, moderngl.Program] = {}
        self._float_targets: list[FloatTarget] = []

    def program(self, vert: str, frag: str, defines: dict[str, int] | None = None) -> moderngl.Program:
        """The linked program of two shader files with ``defines`` (cached)."""
        key = (vert, frag, tuple(sorted((defines or {}).items())))
        if key not in self._programs:
            self._programs[key] = self.ctx.program(vertex_shader=shader_source(vert, defines),
                                                   fragment_shader=shader_source(frag, defines))
        return self._programs[key]

    def float_target(self, components: int = 4, attachments: int = 1) -> FloatTarget:
        """A new resizable float colour target (``attachments`` textures), released with this object."""
        target = FloatTarget(self.ctx, components, attachments)
        self._float_targets.append(target)
        return target

    def dynamic_texture(self, model: DynamicModel, program: moderngl.Program, first_unit: int = 0) -> None:
        """Bind ``model``'s planes (one texture array per channel) and coefficient table (RGBA32F layers) to
        texture units ``first_unit`` … + 3 and set ``dynamic_texture.glsl``'s and ``lut.glsl``'s uniforms."""
        planes, lut = self.cache.get(model, "dynamic texture", lambda: self._dynamic_texture_arrays(model))
        for unit, tex in enumerate([*planes, lut], start=first_unit):
            tex.use(unit)
        set_uniforms(program, planes_y=first_unit, planes_u=first_unit + 1, planes_v=first_unit + 2,
                     lut=first_unit + 3, lut_res=0 if model.lut is None else model.lut.resolution,
                     scale_y=channel_uv_scale(model, 0), scale_u=channel_uv_scale(model, 1),
                     scale_v=channel_uv_scale(model, 2), yuv_to_rgb=column_major(YUV_TO_RGB))

    def _dynamic_texture_arrays(self, model: DynamicModel) -> tuple[list[moderngl.TextureArray], moderngl.TextureArray]:
        planes = [self.cache.texture_array(p[..., None]) for p in channel_planes(model.texture)]
        nv = coefficient_layers(model)
        if model.lut is None:
            table = np.zeros((1, 1, 4 * nv), np.float32)
        else:
            t = model.lut.table if model.lut.domain == "hemisphere" else padded_sphere_table(model.lut.table)
            table = np.zeros((*t.shape[:2], 4 * nv), np.float32)
            table[..., :t.shape[2]] = t
        # (i, j, 4·nv) → (layer, row j, column i, 4)
        lut = self.cache.texture_array(table.reshape(*table.shape[:2], nv, 4).transpose(2, 1, 0, 3))
        return planes, lut

    def make_current(self) -> None:
        """Make this object's context the current one, and leave it so: other contexts of the process may have
        been current, and moderngl's ``with ctx:`` unbinds every context on leaving, which would break nested
        and shared uses (measured: after ``with a: pass`` no call on ``a`` or any other context works)."""
        self.ctx.__enter__()

    def begin_hit_pass(self, target: FloatTarget, camera: Camera) -> moderngl.Framebuffer:
        """Bind and clear ``target`` at the camera's size for a pass that writes each pixel's nearest hit as
        (camera z, u, v, face) — 0 and face −1 where empty — under the LESS test, no culling or blending."""
        _, fbo = target.of(camera.width, camera.height)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, -1.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        self.ctx.depth_func = "<"
        return fbo

    @staticmethod
    def read_hits(fbo: moderngl.Framebuffer, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The hit pass's depth (+∞ empty), uv and face (−1 empty) per pixel."""
        h, w = camera.height, camera.width
        out = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(h, w, 4).astype(np.float64)
        hit = out[..., 0] > 0
        return (np.where(hit, out[..., 0], np.inf), np.where(hit[..., None], out[..., 1:3], 0.0),
                np.where(hit, np.rint(out[..., 3]), -1).astype(np.int32))

    def release(self) -> None:
        """Release every GL object (and the context, if this made it)."""
        self.make_current()
        self.release_resources()
        self.cache.release()
        for prog in self._programs.values():
            prog.release()
        self._programs.clear()
        for target in self._float_targets:
            target.release()
        if self._own:
            self.ctx.release()

    def release_resources(self) -> None:
        """What a subclass made beyond the cache, programs and float targets (called by :meth:`release`)."""


@dataclass(eq=False)
class _Target:
    """Offscreen attachments of one size: colour RGBA32F, camera z R32F, a depth buffer; ``full`` writes
    all, ``colour_only`` only the colour (the additive passes must not add to z). Deferred shading's surface
    record (RGBA32F) is written with z and depth by ``geometry`` and cleared through ``surface_only``."""

    colour: moderngl.Texture
    z: moderngl.Texture
    depth: moderngl.Renderbuffer
    full: moderngl.Framebuffer
    colour_only: moderngl.Framebuffer
    z_only: moderngl.Framebuffer
    surface: moderngl.Texture
    geometry: moderngl.Framebuffer
    surface_only: moderngl.Framebuffer

    def release(self) -> None:
        for obj in (self.full, self.colour_only, self.z_only, self.geometry, self.surface_only, self.colour, self.z,
                    self.surface, self.depth):
            obj.release()


class SurfacePasses(GpuBase):
    """The surface techniques' drawing state: a colour + camera-z frame, mesh vertex arrays, pass states.

    Colour accumulates in RGBA32F, so multi-pass techniques add and subtract signed contributions without
    clamping or 8-bit rounding between passes; depth is a 24-bit depth buffer used for visibility only, and the
    exact camera z (a perspective-correct varying) goes to an R32F attachment (0 = empty).
    """

    def __init__(self, ctx: moderngl.Context | None = None, *, max_texture_units: int | None = None):
        super().__init__(ctx, max_texture_units=max_texture_units)
        self.target: _Target | None = None

    def target_of(self, width: int, height: int) -> _Target:
        """The frame's attachments at ``width`` × ``height`` (remade when the size changes)."""
        old = self.target
        if old is not None and old.colour.size == (width, height):
            return old
        size = (width, height)
        colour = self.ctx.texture(size, 4, dtype="f4")
        z = self.ctx.texture(size, 1, dtype="f4")
        surface = self.ctx.texture(size, 4, dtype="f4")
        for tex in (colour, z, surface):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        depth = self.ctx.depth_renderbuffer(size)
        self.target = _Target(colour, z, depth, self.ctx.framebuffer([colour, z], depth),
                              self.ctx.framebuffer([colour], depth), self.ctx.framebuffer([z]), surface,
                              self.ctx.framebuffer([surface, z], depth), self.ctx.framebuffer([surface]))
        # Bind the new target before deleting the old: moderngl re-binds the last used framebuffer after
        # creating one, and re-binding a deleted one is GL_INVALID_OPERATION.
        self.target.full.use()
        if old is not None:
            old.release()
        return self.target

    def mesh_vao(self, program: moderngl.Program, mesh: TriangleMesh) -> moderngl.VertexArray:
        """The vertex array of ``mesh`` (positions, UVs, normals; model frame) for ``program`` (cached)."""
        vbo, ibo = self.cache.get(mesh, "buffers", lambda: self._mesh_buffers(mesh))
        return self.cache.get(mesh, ("vao", program.glo), lambda: self.cache.vertex_array(
            program, [(vbo, *_layout(program, _ATTRIBUTES))], ibo))

    def instanced_vao(self, program: moderngl.Program, mesh: TriangleMesh, instances: np.ndarray
                      ) -> moderngl.VertexArray:
        """The vertex array of ``mesh`` with per-instance attributes (``transform.glsl``'s INSTANCED ones, one
        row of :data:`INSTANCE_FLOATS` float32 per instance) for ``program``: both cached per mesh; the instance
        buffer grows as needed and is rewritten each frame."""
        vbo, ibo = self.cache.get(mesh, "buffers", lambda: self._mesh_buffers(mesh))
        data = np.ascontiguousarray(instances, np.float32).tobytes()
        buffer = self.cache.get(mesh, ("instances", program.glo), lambda: self.cache.buffer(reserve=len(data)))
        if buffer.size < len(data):
            buffer.orphan(len(data))  # the same GL buffer, reallocated: the cached vertex array stays valid
        buffer.write(data)
        layout, *used = _layout(program, _INSTANCE_ATTRIBUTES)
        return self.cache.get(mesh, ("instanced vao", program.glo), lambda: self.cache.vertex_array(
            program, [(vbo, *_layout(program, _ATTRIBUTES)), (buffer, f"{layout}/i", *used)], ibo))

    def first_pass(self) -> None:
        """State of an object's first (or only) pass: replace colour and z, depth test LESS, depth writes."""
        self.ctx.disable(moderngl.BLEND)
        self.ctx.depth_func = "<"
        self.target.full.depth_mask = True
        self.target.full.use()

    def additive_pass(self, equation: int = moderngl.FUNC_ADD) -> None:
        """State of a later pass: blend src ± dst into colour only, depth test LEQUAL against the first pass's
        depths (identical: same vertex shader, ``invariant gl_Position``), no depth writes."""
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.ctx.blend_equation = equation
        self.ctx.depth_func = "<="
        self.target.colour_only.depth_mask = False
        self.target.colour_only.use()

    def release_resources(self) -> None:
        if self.target is not None:
            # Leave a live framebuffer bound (the window's, or 0): moderngl re-binds the last used one after
            # creating a framebuffer, and a deleted one would be GL_INVALID_OPERATION in a shared context.
            (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
            self.target.release()
            self.target = None

    def _mesh_buffers(self, mesh: TriangleMesh) -> tuple[moderngl.Buffer, moderngl.Buffer]:
        n = len(mesh.positions)
        uvs = np.zeros((n, 2), np.float32) if mesh.uvs is None else mesh.uvs
        data = np.hstack([mesh.positions, uvs, mesh.vertex_normals()]).astype(np.float32)
        return self.cache.buffer(data.tobytes()), self.cache.buffer(mesh.faces.astype(np.int32).tobytes())
