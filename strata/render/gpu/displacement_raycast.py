"""GPU ray casting of displacement-mapped meshes, the meso tier (thesis §5.2.2), matching
:func:`strata.render.displacement_raycast.raycast_displaced` (tetrahedral mode).

**Geometry.** Every prism of the displacement volume (full [−s, s] or tight per-triangle [min d, max d],
``options.tight``) is split into its three tetrahedra exactly as the CPU reference does (by vertex index
order, :func:`~strata.render.displacement_raycast.prism_tetrahedra`), and each tetrahedron is drawn as its four
faces (12 object-space vertices; ``displacement.vert``). The faces are rasterized with clip z forced to 0, so
nothing is cut by a near or far plane; visibility comes from the fragment shader's own depth.

**Per tetrahedron data** (an SSBO indexed by gl_VertexID / 12, computed on the CPU in float64 each frame
because it depends on the camera centre): the rows of M⁻¹ with the ray origin's barycentrics λ_o in w, the
rows of the object → (u, v, h) map G with the origin's texture point in w, and the base triangle.

**Fragment** (``displacement.frag``): the ray through the pixel centre, r = L⁻¹Rᵀ K⁻¹ (x, y, 1) (camera z 1 per
unit t), enters and leaves the tetrahedron through its planes λ_k = 0; only the face the ray enters through
does the work (the exit face when the camera is inside), so each tetrahedron is searched once per pixel.
The segment is sampled at N points (``options.samples``, or the variable rate of §5.4.3 from its length in
texels) against the R32F height texture (LINEAR, CLAMP_TO_EDGE: the CPU's bilinear), the first above →
below crossing is secant-refined, and a fragment without a hit is discarded. gl_FragDepth = t / far (far
beyond every prism vertex) with the ordinary LESS test keeps the nearest hit over all tetrahedra; the
RGBA32F attachment receives (camera z, u, v, base triangle). The shading normal is looked up on the CPU
from the hit's uv, as the reference does.

A fragment cannot see the hits of other tetrahedra (gl_FragDepth is written, so the GL's own early depth test
is off), and stats hold only ``hits``. The performance options of §5.4 (:class:`RaycastOptions`, off by
default):

* ``early_z`` — a depth pre-pass (``displacement_inner.vert/.frag``) draws the *prism bottoms*, the base pushed
  inward by each prism's d_lo (−s − pad, or face_range[:, 0] − pad when tight), only the camera-facing ones,
  with colour writes of their camera z to an R32F target under the LESS test. The march then reads that z at
  its pixel and discards the fragment when its segment *starts* behind it (t_in > z_occ (1 + 1e-5)). What is
  culled is exactly the tetrahedron segments lying wholly behind the nearest camera-facing prism bottom. A ray
  reaching the front of a prism bottom is inside that prism below the displaced surface (d_lo ≤ d there), so
  when the camera is outside and the volume is closed, watertight and not self-intersecting it has crossed the
  surface already: the nearest hit is in front of the occluder and the image is unchanged (the tests: same
  frame to the bit on the sphere, full and tight, and on the open grid with full volumes). Where that fails
  it can only *lose* hits: tight prisms' maps differ on shared walls, so a grazing ray may slip through the
  crack (2 of 5881 pixels on the grazing grid, 1–10 of ~15k on the bunny), and a −s bottom can poke through
  the other side of a part thinner than 2s (the bunny's ears with full volumes, 11–77 pixels). The test is
  done in the shader because the GL's early depth test does not run with gl_FragDepth written.
* ``sort`` — the tetrahedra are drawn front to back by their centroid's camera z, through an index buffer
  rewritten each frame (gl_VertexID is then the index, so the SSBO lookup is unchanged). The image is the same
  (up to ties); with the late depth test it saves only depth/colour writes, not marches.
* ``silhouette_only`` (§5.4.4) — a base triangle is a *silhouette* one when some vertex has |n̂·v̂| <
  ``silhouette_threshold`` (default 0.3; n̂ the unit vertex normal, v̂ the unit direction to the camera centre) or
  its vertices' n·v change sign. Only the prisms of the silhouette triangles and of their one ring (the triangles
  sharing a vertex, so a neighbour's displaced surface overhanging a silhouette triangle is still found) are
  marched; everything else is bump mapping, :class:`~strata.render.gpu.displacement_parallax.GpuParallax` with 0
  steps (the base surface's depth and its own uv). Per pixel the nearer of the two wins, the bump only where its
  base triangle is not a silhouette one. The object frame must be the world (no ``transform``), as for
  :class:`~strata.render.gpu.displacement_parallax.GpuParallax`. On the 320-face test sphere the mask's IoU with the
  full march is 0.994 at 0.3 (0.979 at 0.2).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.render.displacement_volume import (
    INTERACTIVE,
    DisplacedFrame,
    HitAppearance,
    RaycastOptions,
    finish_frame,
    object_frame,
    planar_normals,
    planar_setup,
    ray_setup,
    rectangle_of,
    tetrahedron_maps,
    volume_bounds,
)
from strata.render.gpu.base import GpuBase, clip_matrix, dynamic_texture_defines
from strata.render.gpu.context import (
    column_major,
    float_texture,
    set_uniforms,
)
from strata.render.gpu.displacement_parallax import GpuParallax

if TYPE_CHECKING:
    from strata.model.displacement_bake import DisplacementMap

# the faces of a tetrahedron (v0, v1, v2, v3): face k is the one opposite vertex k
_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]], dtype=np.int64)


class GpuDisplacement(GpuBase):
    """Renders :class:`~strata.model.displacement_bake.DisplacementMap` surfaces on a moderngl context (its own
    headless EGL one by default, or one shared with other GPU classes)."""

    def __init__(self, ctx: moderngl.Context | None = None):
        super().__init__(ctx)
        self._inner_target = self.float_target(components=1)
        self._parallax: GpuParallax | None = None
        self._target = self.float_target(attachments=2)  # the hits, and a three-tier object's colour

    @property
    def tetra_program(self) -> moderngl.Program:
        return self.program("displacement.vert", "displacement.frag")

    def render(self, dmap: DisplacementMap, camera: Camera, options: RaycastOptions | None = None,
               transform: np.ndarray | None = None, appearance: HitAppearance | None = None) -> DisplacedFrame:
        """The displaced surface of ``dmap`` (object frame; ``transform`` 4×4 object → world) seen by
        ``camera``: depth (camera z, +∞ empty), uv, normal and base triangle per pixel; with ``appearance``
        also its dynamic texture at the hits, blended in the ray-casting fragment (``colour``)."""
        self.make_current()
        return self._render(dmap, camera, options or RaycastOptions(), transform, appearance)

    def tetra_appearance_program(self, appearance: HitAppearance) -> moderngl.Program:
        return self.program("displacement.vert", "displacement.frag",
                            {"APPEARANCE": 1, **dynamic_texture_defines(appearance.model)})

    def _render(self, dmap: DisplacementMap, camera: Camera, options: RaycastOptions,
                transform: np.ndarray | None, appearance: HitAppearance | None = None) -> DisplacedFrame:
        if options.exact:
            raise ValueError("the GPU ray caster does the tetrahedral approximation only, not exact mode")
        mesh = dmap.base
        if mesh.uvs is None or mesh.normals is None:
            raise ValueError("the displacement map's base mesh needs uvs and normals")
        linear, offset = object_frame(transform)
        origin, pixel_to_dir = ray_setup(camera, linear, offset)
        self.cache.collect()
        program = self.tetra_program if appearance is None else self.tetra_appearance_program(appearance)
        vbo, maps = self.cache.get(dmap, ("tets", options.tight), lambda: self._geometry(dmap, options.tight))
        vao = self.cache.get(dmap, ("tets_vao", options.tight, program.glo),  # a vertex array is its program's
                             lambda: self.ctx.vertex_array(program, [(vbo, "3f", "in_position")]))
        verts, m_inv, g_map, tex0, faces = maps
        height = self.cache.get(dmap, "height", lambda: self._height(dmap))
        ssbo = self.cache.get(dmap, ("ssbo", options.tight), lambda: self.ctx.buffer(reserve=len(faces) * 112))

        rel = origin - verts[:, 0]
        data = np.zeros((len(faces), 7, 4), np.float64)
        data[:, 0:3, :3] = m_inv
        data[:, 0:3, 3] = np.einsum("kij,kj->ki", m_inv, rel)
        data[:, 3:6, :3] = g_map
        data[:, 3:6, 3] = tex0 + np.einsum("kij,kj->ki", g_map, rel)
        data[:, 6, 0] = faces
        ssbo.write(data.astype(np.float32).tobytes())

        # depth scale: beyond every tetrahedron vertex's camera z
        world = verts.reshape(-1, 3) @ linear.T + offset
        z = camera.to_camera(world)[:, 2]
        depth_far = max(float(z.max()), options.near) * 1.01 + 1e-6

        # the tetrahedra drawn, in order: all in build order, or the silhouette prisms' and / or sorted
        ids = None
        if options.silhouette_only:
            if transform is not None and not np.allclose(transform, np.eye(4)):
                raise ValueError("silhouette_only draws the bump-mapped base in the object frame: no transform")
            silhouette = self._silhouette_faces(mesh, origin, options.silhouette_threshold)
            ids = np.flatnonzero(one_ring(mesh.faces, silhouette)[faces])  # silhouette prisms and their ring
        if options.sort:
            z_row = camera.R[2] @ linear
            centroid_z = verts.mean(axis=1) @ z_row
            ids = np.arange(len(faces)) if ids is None else ids
            ids = ids[np.argsort(centroid_z[ids], kind="stable")]

        occluder = None
        if options.early_z:
            occluder = self._inner_pass(dmap, camera, options.tight, origin, linear, offset, depth_far)
            occluder.use(1)
        ssbo.bind_to_storage_buffer(0)
        h_abs = float(np.abs(dmap.height).max())
        uniforms = dict(pixel_to_dir=column_major(pixel_to_dir), near_t=options.near, entry_tol=1e-5 * (h_abs + 1e-30),
                        samples=options.samples, variable_rate=int(options.variable), rate=options.samples_per_texel,
                        min_samples=options.min_samples, max_samples=options.max_samples,
                        early_z=int(occluder is not None), occluder=1, occluder_tol=1e-5)
        vertices = -1
        if ids is not None:
            vao, ibo = self.cache.get(dmap, ("tets_indexed", options.tight, program.glo),
                                      lambda: self._indexed(program, vbo, len(faces)))
            index = (ids[:, None] * 12 + np.arange(12)).astype(np.int32).ravel()
            if len(index):
                ibo.write(index.tobytes())
            vertices = len(index)
        colour = None
        if appearance is not None:
            if options.silhouette_only:
                raise ValueError("silhouette_only bump-maps the base: it does not colour a three-tier object")
            self.dynamic_texture(appearance.model, program, first_unit=2)
            set_uniforms(program, eye_model=origin, light_model=np.asarray(appearance.light, np.float64))
        if vertices == 0:
            H, W = camera.height, camera.width
            depth, uv, face = np.full((H, W), np.inf), np.zeros((H, W, 2)), np.full((H, W), -1, np.int32)
            colour = None if appearance is None else np.zeros((H, W, 3), np.float32)
        else:
            depth, uv, face = self._draw(program, vao, height, camera, linear, offset, depth_far, uniforms, vertices)
            if appearance is not None:
                colour = self._read_colour(camera)
        frame = finish_frame(dmap.normals, depth, uv, face, linear, {})
        if colour is not None:
            frame = replace(frame, colour=np.where(frame.mask[..., None], colour, 0.0).astype(np.float32))
        if not options.silhouette_only:
            return frame
        return _composite(frame, self._bump().render(dmap, camera, steps=0), silhouette)

    def render_planar(self, height: np.ndarray, scale: float, rect_transform: np.ndarray, camera: Camera,
                      n_samples: int = 32, near: float = 1e-6) -> DisplacedFrame:
        """The GPU counterpart of :func:`~strata.render.displacement_raycast.raycast_planar`: ``height`` H×W in
        [0, 1] displaced by ``scale`` along the rectangle's normal, local (u, v, w) → world by the affine
        ``rect_transform``, ``n_samples`` samples per ray (ends included)."""
        self.make_current()
        return self._render_planar(height, scale, rect_transform, camera, n_samples, near)

    def _render_planar(self, height: np.ndarray, scale: float, rect_transform: np.ndarray, camera: Camera,
                       n_samples: int, near: float) -> DisplacedFrame:
        linear, offset, origin, pixel_to_dir, box = planar_setup(scale, rect_transform, camera, n_samples)
        hmap = np.ascontiguousarray(height, dtype=np.float32)
        self.cache.collect()
        planar = self.program("displacement_planar.vert", "displacement_planar.frag")
        vbo = self.ctx.buffer(_box_faces(scale).tobytes())
        vao = self.ctx.vertex_array(planar, [(vbo, "3f 3f", "in_position", "in_outward")])
        tex = float_texture(self.ctx, hmap)
        z = camera.to_camera(box @ linear.T + offset)[:, 2]
        try:
            depth, uv, face = self._draw(planar, vao, tex, camera, linear, offset,
                                         max(float(z.max()), near) * 1.01 + 1e-6, dict(
                                             pixel_to_dir=column_major(pixel_to_dir), origin=origin, scale=scale,
                                             near_t=near, entry_tol=1e-5 * scale, samples=n_samples))
        finally:
            for obj in (vao, vbo, tex):
                obj.release()
        face[np.isfinite(depth)] = 0
        return finish_frame(planar_normals(hmap.astype(np.float64), float(scale)), depth, uv, face, linear, {})

    def release_resources(self) -> None:
        if self._parallax is not None:
            self._parallax.release()
            self._parallax = None

    # -- internals --------------------------------------------------------------------------------

    def _geometry(self, dmap: DisplacementMap, tight: bool):
        """The vertex buffer of every non-degenerate tetrahedron's faces and its per-tetrahedron maps."""
        X, m_inv, g_map, tex0, ok = tetrahedron_maps(dmap, volume_bounds(dmap, tight))
        faces = np.broadcast_to(np.arange(len(ok))[:, None], ok.shape)[ok]
        verts, m_inv, g_map, tex0 = X[ok], m_inv[ok], g_map[ok], tex0[ok]
        tris = verts[:, _FACES].reshape(-1, 3)  # (T · 12, 3)
        vbo = self.ctx.buffer(tris.astype(np.float32).tobytes())
        return vbo, (verts, m_inv, g_map, tex0, faces)

    def _draw(self, program: moderngl.Program, vao: moderngl.VertexArray, height: moderngl.Texture,
              camera: Camera, linear: np.ndarray, offset: np.ndarray, depth_far: float, uniforms: dict,
              vertices: int = -1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw ``vao`` (object frame) into the RGBA32F target and read back depth (+∞ empty), uv and face."""
        mvp = _mvp(camera, linear, offset)
        fbo = self.begin_hit_pass(self._target, camera)
        height.use(0)
        set_uniforms(program, mvp=column_major(mvp), height=0, depth_far=depth_far, **uniforms)
        vao.render(moderngl.TRIANGLES, vertices=vertices)
        return self.read_hits(fbo, camera)

    def _read_colour(self, camera: Camera) -> np.ndarray:
        """The hit pass's second attachment: the dynamic texture's linear RGB per pixel."""
        _, fbo = self._target.of(camera.width, camera.height)
        data = fbo.read(attachment=1, components=4, dtype="f4")
        return np.frombuffer(data, np.float32).reshape(camera.height, camera.width, 4)[..., :3]

    def _indexed(self, program: moderngl.Program, vbo: moderngl.Buffer, n_tets: int):
        """A vertex array over the tetrahedra's face vertices drawn through an index buffer (a subset and / or
        an order; gl_VertexID is then the index, so the SSBO lookup is unchanged)."""
        ibo = self.ctx.buffer(reserve=max(n_tets, 1) * 12 * 4)
        vao = self.ctx.vertex_array(program, [(vbo, "3f", "in_position")], index_buffer=ibo,
                                    index_element_size=4)
        return vao, ibo

    def _silhouette_faces(self, mesh, origin: np.ndarray, threshold: float) -> np.ndarray:
        """(F,) bool: base triangles near the silhouette, where some vertex has |n̂·v̂| < ``threshold`` (v̂ the
        unit direction to the camera centre, object frame) or the vertices' n·v change sign."""
        p = np.asarray(mesh.positions, np.float64)
        n = np.asarray(mesh.normals, np.float64)
        v = origin - p
        c = (n * v).sum(1) / np.maximum(np.linalg.norm(n, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
        c = c[np.asarray(mesh.faces, np.int64)]
        return (np.abs(c) < threshold).any(1) | ((c.min(1) < 0) & (c.max(1) > 0))

    def _bump(self) -> GpuParallax:
        if self._parallax is None:
            self._parallax = GpuParallax(self.ctx)
        return self._parallax

    def _inner_pass(self, dmap: DisplacementMap, camera: Camera, tight: bool, origin: np.ndarray,
                    linear: np.ndarray, offset: np.ndarray, depth_far: float) -> moderngl.Texture:
        """The early-z pre-pass: the camera z of the nearest camera-facing prism bottom per pixel (R32F,
        1e30 where none), the bottoms being the base pushed by d_lo (face_range[:, 0] − pad when tight)."""
        bottoms = self.cache.get(dmap, ("bottoms", tight), lambda: _prism_bottoms(dmap, tight))
        geo = np.cross(bottoms[:, 1] - bottoms[:, 0], bottoms[:, 2] - bottoms[:, 0])
        facing = (geo * (origin - bottoms[:, 0])).sum(1) > 0
        tris = np.ascontiguousarray(bottoms[facing].reshape(-1, 3), np.float32)
        inner = self.program("displacement_inner.vert", "displacement_inner.frag")
        W, H = camera.width, camera.height
        tex, fbo = self._inner_target.of(W, H)
        fbo.use()
        fbo.clear(1e30, 0.0, 0.0, 0.0, depth=1.0)
        if len(tris):
            self.ctx.enable(moderngl.DEPTH_TEST)
            self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
            self.ctx.depth_func = "<"
            z_row = np.append(camera.R[2] @ linear, camera.R[2] @ offset + camera.t[2])
            set_uniforms(inner, mvp=column_major(_mvp(camera, linear, offset)), z_row=z_row,
                         depth_far=depth_far)
            vbo = self.ctx.buffer(tris.tobytes())
            vao = self.ctx.vertex_array(inner, [(vbo, "3f", "in_position")])
            try:
                vao.render(moderngl.TRIANGLES)
            finally:
                vao.release()
                vbo.release()
        return tex

    def _height(self, dmap: DisplacementMap) -> moderngl.Texture:
        return float_texture(self.ctx, dmap.height)


def _mvp(camera: Camera, linear: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Object → clip (any near / far: clip z is replaced in the vertex shaders)."""
    view = np.eye(4)
    view[:3, :3], view[:3, 3] = camera.R, camera.t
    model = np.eye(4)
    model[:3, :3], model[:3, 3] = linear, offset
    return clip_matrix(camera, 1.0, 2.0) @ view @ model


def _prism_bottoms(dmap: DisplacementMap, tight: bool) -> np.ndarray:
    """(F, 3, 3) float64: each base triangle pushed along its vertex normals by its prism's d_lo, wound so its
    geometric normal points the way the vertex normals do (outward, towards the displaced surface)."""
    mesh = dmap.base
    f = np.asarray(mesh.faces, np.int64)
    p, n = np.asarray(mesh.positions, np.float64)[f], np.asarray(mesh.normals, np.float64)[f]
    tri = p + volume_bounds(dmap, tight)[:, 0, None, None] * n
    geo = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = (geo * n.sum(1)).sum(1) < 0
    tri[flip] = tri[flip][:, ::-1]
    return tri


def one_ring(faces: np.ndarray, selected: np.ndarray) -> np.ndarray:
    """(F,) bool: the ``selected`` triangles and every triangle sharing a vertex with one."""
    f = np.asarray(faces, np.int64)
    near = np.zeros(int(f.max()) + 1 if len(f) else 0, bool)
    near[f[selected].ravel()] = True
    return near[f].any(axis=1)


def _composite(tetra: DisplacedFrame, bump: DisplacedFrame, silhouette: np.ndarray) -> DisplacedFrame:
    """``silhouette_only``: per pixel the nearer of the marched silhouette prisms' hit and the bump-mapped base,
    the latter only where its triangle is not a silhouette one (those are the march's)."""
    bump_ok = bump.mask & ~silhouette[np.maximum(bump.face, 0)]
    use_bump = bump_ok & ~(tetra.depth < bump.depth)
    pick = use_bump[..., None]
    depth = np.where(use_bump, bump.depth, tetra.depth)
    return DisplacedFrame(depth, np.where(pick, bump.uv, tetra.uv), np.where(pick, bump.normal, tetra.normal),
                          np.where(use_bump, bump.face, tetra.face), {"hits": int(np.isfinite(depth).sum())})


def _box_faces(scale: float) -> np.ndarray:
    """(36, 6) float32: the 12 triangles of the box [0, 1]² × [0, scale], each vertex with its face's
    outward normal."""
    rows = []
    for axis in range(3):
        top = scale if axis == 2 else 1.0
        for side, value in ((-1.0, 0.0), (1.0, top)):
            a, b = [c for c in range(3) if c != axis]
            extent = {c: (scale if c == 2 else 1.0) for c in (a, b)}
            quad = []
            for i, j in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.zeros(3)
                p[axis], p[a], p[b] = value, i * extent[a], j * extent[b]
                quad.append(p)
            normal = np.zeros(3)
            normal[axis] = side
            for k in (0, 1, 2, 0, 2, 3):
                rows.append(np.concatenate([quad[k], normal]))
    return np.asarray(rows, np.float32)


class Tetra(GpuDisplacement):
    """The ``tetra`` technique: tetrahedral ray casting with tight volumes and variable sampling; a three-tier
    object's dynamic texture is blended at the hit in the same fragment."""

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None) -> DisplacedFrame:
        return self.render(dmap, camera, INTERACTIVE, appearance=appearance)


class Planar(GpuDisplacement):
    """The ``planar`` technique: the §5.2.1 algorithm on a map whose base is one rectangle."""

    @staticmethod
    def check_map(dmap: DisplacementMap) -> None:
        """:class:`InputError` unless the base is one rectangle displaced along one normal (``rectangle_of``)."""
        rectangle_of(dmap)

    def cast(self, dmap: DisplacementMap, camera: Camera, appearance: HitAppearance | None = None) -> DisplacedFrame:
        rectangle, s = rectangle_of(dmap), max(dmap.scale, 1e-12)  # a flat map still draws its rectangle
        return self.render_planar((dmap.height + s) / (2 * s), 2 * s, rectangle, camera, INTERACTIVE.samples)
