"""The GPU renderer: offscreen frames and window drawing of a scene with one of the §4.5 techniques.

**Projection.** Camera coordinates are OpenCV's (x right, y down, z forward) and pixel centres are integers
(:mod:`strata.core.camera`). The clip matrix maps pixel u = (f_x x + s y)/z + c_x to window x = u + ½
(the centre of window pixel u), and likewise v to window y = v + ½, so framebuffer row 0 is image row 0 and
an offscreen read-back needs no flip (for a window, :meth:`GpuRenderer.draw` flips in its output pass):

    P = [[2f_x/W, 2s/W,   (2c_x + 1)/W − 1, 0],
         [0,      2f_y/H, (2c_y + 1)/H − 1, 0],
         [0,      0,      (f + n)/(f − n),  −2fn/(f − n)],
         [0,      0,      1,                0]],

with w_clip = z. Both windings are drawn (no culling): the mirrored y turns GL's winding around anyway, and
the CPU reference draws both. Near and far come from the scene's bounding box in camera space with a 5 %
margin (near at least 10⁻⁴ far). Depth is the exact camera z, interpolated perspective-correctly as a
varying and written to an R32F attachment (0 = empty, read back as +∞).

**Frame.** Colour accumulates in RGBA32F, so the multi-pass techniques add and subtract signed contributions
without clamping or 8-bit rounding between passes; depth is a 24-bit depth buffer used for visibility only.
Ordinary objects are drawn first with the Phong program (:mod:`.material`), then each dynamic-textured
object with the technique (:mod:`.blend`, :mod:`.packed`, :mod:`.single`).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.render.frame import Frame
from strata.render.gpu import blend, material, packed, single
from strata.render.gpu.context import Limits, ResourceCache, column_major, create_context, set_uniforms, shader_source
from strata.render.scene import GRANULARITIES, Granularity, Scene, SceneObject

TECHNIQUES: tuple[str, ...] = ("blend", "packed", "single")
_MODULES = {"blend": blend, "packed": packed, "single": single}
_ATTRIBUTES = (("in_position", "3f"), ("in_uv", "2f"), ("in_normal", "3f"))  # interleaved, float32


def clip_matrix(camera: Camera, near: float, far: float) -> np.ndarray:
    """The 4×4 camera → clip matrix of the module docstring."""
    K, w, h = camera.K, camera.width, camera.height
    return np.array([
        [2 * K[0, 0] / w, 2 * K[0, 1] / w, (2 * K[0, 2] + 1) / w - 1, 0.0],
        [0.0, 2 * K[1, 1] / h, (2 * K[1, 2] + 1) / h - 1, 0.0],
        [0.0, 0.0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, 1.0, 0.0]])


def depth_range(scene: Scene, camera: Camera) -> tuple[float, float]:
    """(near, far) around the scene's bounding box in camera space, with a 5 % margin."""
    lo, hi = scene.bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    z = camera.to_camera(corners)[:, 2]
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


@dataclass(eq=False)
class _Target:
    """Offscreen attachments of one size: colour RGBA32F, camera z R32F, a depth buffer; ``full`` writes
    all, ``colour`` only the colour (the additive passes must not add to z)."""

    colour: moderngl.Texture
    z: moderngl.Texture
    depth: moderngl.Renderbuffer
    full: moderngl.Framebuffer
    colour_only: moderngl.Framebuffer
    z_only: moderngl.Framebuffer


class GpuRenderer:
    """Renders scenes with the techniques of thesis §4.5 on a moderngl context (its own EGL one by default).

    ``max_texture_units`` caps the texture units the packed technique uses per pass (to exercise or measure
    its multi-pass path); by default it uses all GL_MAX_TEXTURE_IMAGE_UNITS.
    """

    def __init__(self, ctx: moderngl.Context | None = None, *, max_texture_units: int | None = None):
        self._own = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self.limits = Limits.of(self.ctx, max_texture_units)
        self.cache = ResourceCache(self.ctx)
        self._programs: dict[tuple, moderngl.Program] = {}
        self._target: _Target | None = None
        self._encode_vao: moderngl.VertexArray | None = None

    # -- public API -------------------------------------------------------------------------------

    def supports(self, scene: Scene, technique: str, granularity: Granularity) -> None:
        """Raise :class:`UnsupportedTechnique` (a GL limit) or :class:`InputError` (a technique or granularity it
        does not do) unless the scene can be drawn so."""
        if technique not in TECHNIQUES:
            raise InputError("technique", "technique", f"expected one of {TECHNIQUES}, got {technique!r}")
        if granularity not in GRANULARITIES:
            raise InputError(technique, "granularity", f"expected one of {GRANULARITIES}, got {granularity!r}")
        module = _MODULES[technique]
        if granularity not in module.GRANULARITIES:
            raise InputError(technique, "granularity", f"the {technique} technique does granularity "
                             f"{' or '.join(module.GRANULARITIES)}, not {granularity!r}")
        for obj in scene.objects:
            if obj.model is None:
                material.check(self.limits, obj, scene)
            else:
                module.check(self.limits, obj.model, granularity)

    def render(self, scene: Scene, camera: Camera, technique: str, granularity: Granularity = "object") -> Frame:
        """The scene as ``camera`` sees it: linear RGB colour (background where empty) and camera z (+∞ empty)."""
        target = self._draw_offscreen(scene, camera, technique, granularity)
        h, w = camera.height, camera.width
        colour = np.frombuffer(target.colour.read(), np.float32).reshape(h, w, 4)[..., :3].copy()
        z = np.frombuffer(target.z.read(), np.float32).reshape(h, w).copy()
        z[~(z > 0)] = np.inf
        return Frame(colour, z)

    def draw(self, scene: Scene, camera: Camera, technique: str, granularity: Granularity,
             framebuffer: moderngl.Framebuffer) -> None:
        """Draw into ``framebuffer`` (a window): sRGB-encoded 8-bit colour, image row 0 at the window's top."""
        target = self._draw_offscreen(scene, camera, technique, granularity)
        prog = self.program("encode.vert", "encode.frag")
        if self._encode_vao is None:
            self._encode_vao = self.cache.vertex_array(prog, [])
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        framebuffer.use()
        x, y, w, h = framebuffer.viewport
        self.ctx.viewport = (x, y, w, h)
        target.colour.use(0)
        set_uniforms(prog, image=0, size=np.array([w, h], np.float32))
        self._encode_vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        """Release every GL object (and the context, if the renderer made it)."""
        self.cache.release()
        for prog in self._programs.values():
            prog.release()
        self._programs.clear()
        if self._target is not None:
            # Leave a live framebuffer bound (the window's, or 0): moderngl re-binds the last used one after
            # creating a framebuffer, and a deleted one would be GL_INVALID_OPERATION in a shared context.
            (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
            _release_target(self._target)
            self._target = None
        if self._own:
            self.ctx.release()

    # -- shared by the technique modules ----------------------------------------------------------

    def program(self, vert: str, frag: str, defines: dict[str, int] | None = None) -> moderngl.Program:
        """The linked program of two shader files with ``defines`` (cached)."""
        key = (vert, frag, tuple(sorted((defines or {}).items())))
        if key not in self._programs:
            self._programs[key] = self.ctx.program(vertex_shader=shader_source(vert, defines),
                                                   fragment_shader=shader_source(frag, defines))
        return self._programs[key]

    def mesh_vao(self, program: moderngl.Program, mesh: TriangleMesh) -> moderngl.VertexArray:
        """The vertex array of ``mesh`` (positions, UVs, normals; model frame) for ``program`` (cached)."""
        vbo, ibo = self.cache.get(mesh, "buffers", lambda: self._mesh_buffers(mesh))
        # Attributes a program does not use are linked away; their bytes become padding ("12x": 12 bytes).
        used = [name for name, _ in _ATTRIBUTES if program.get(name, None) is not None]
        layout = " ".join(fmt if name in used else f"{4 * int(fmt[0])}x" for name, fmt in _ATTRIBUTES)
        return self.cache.get(mesh, ("vao", program.glo), lambda: self.cache.vertex_array(
            program, [(vbo, layout, *used)], ibo))

    def first_pass(self) -> None:
        """State of an object's first (or only) pass: replace colour and z, depth test LESS, depth writes."""
        self.ctx.disable(moderngl.BLEND)
        self.ctx.depth_func = "<"
        self._target.full.depth_mask = True
        self._target.full.use()

    def additive_pass(self, equation: int = moderngl.FUNC_ADD) -> None:
        """State of a later pass: blend src ± dst into colour only, depth test LEQUAL against the first pass's
        depths (identical: same vertex shader, ``invariant gl_Position``), no depth writes."""
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.ctx.blend_equation = equation
        self.ctx.depth_func = "<="
        self._target.colour_only.depth_mask = False
        self._target.colour_only.use()

    # -- internals --------------------------------------------------------------------------------

    def _mesh_buffers(self, mesh: TriangleMesh) -> tuple[moderngl.Buffer, moderngl.Buffer]:
        n = len(mesh.positions)
        uvs = np.zeros((n, 2), np.float32) if mesh.uvs is None else mesh.uvs
        data = np.hstack([mesh.positions, uvs, mesh.vertex_normals()]).astype(np.float32)
        return self.cache.buffer(data.tobytes()), self.cache.buffer(mesh.faces.astype(np.int32).tobytes())

    def _draw_offscreen(self, scene: Scene, camera: Camera, technique: str, granularity: Granularity) -> _Target:
        scene.validated()
        camera.validated("camera")
        self.supports(scene, technique, granularity)
        self.cache.collect()
        target = self._target_of(camera.width, camera.height)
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
        for obj in scene.objects:
            if obj.model is not None:
                _MODULES[technique].draw(self, view, obj, granularity)
        self.ctx.disable(moderngl.BLEND)
        return target

    def _target_of(self, width: int, height: int) -> _Target:
        old = self._target
        if old is not None and old.colour.size == (width, height):
            return old
        size = (width, height)
        colour = self.ctx.texture(size, 4, dtype="f4")
        z = self.ctx.texture(size, 1, dtype="f4")
        for tex in (colour, z):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        depth = self.ctx.depth_renderbuffer(size)
        self._target = _Target(colour, z, depth, self.ctx.framebuffer([colour, z], depth),
                               self.ctx.framebuffer([colour], depth), self.ctx.framebuffer([z]))
        # Bind the new target before deleting the old: moderngl re-binds the last used framebuffer after
        # creating one, and re-binding a deleted one is GL_INVALID_OPERATION.
        self._target.full.use()
        if old is not None:
            _release_target(old)
        return self._target


def _release_target(t: _Target) -> None:
    for obj in (t.full, t.colour_only, t.z_only, t.colour, t.z, t.depth):
        obj.release()
