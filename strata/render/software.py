"""The CPU reference renderer: the ground truth every GPU technique is measured against (thesis §4.4, §4.6).

All objects' triangles are rasterized together in world space (:mod:`strata.core.rasterize`: pixel
centres, z-buffer, exact top-left fill rule), so each pixel knows its visible face and perspective-correct
barycentrics b. Attributes a (UV, model-frame position, normal, per-vertex coefficients) are interpolated as
a = Σ b_i a_i, which is what a GPU's perspective-correct varyings give.

Textures are sampled as a GPU samples them (:mod:`strata.render.sampling`), so at texel centres a dynamic
texture equals :meth:`~strata.model.dynamic_texture.DynamicTexture.reconstruct`.

A dynamic-textured pixel is t_c = Σ_p y_p · plane_{c,p}(uv) over the channel's planes (the mean with y_0 = 1,
then the basis), with y the coefficients at the pixel's granularity (:mod:`strata.render.scene`); then
YUV → RGB. Ordinary materials follow the Phong equation of :mod:`strata.render.scene`.
"""

from __future__ import annotations

import numpy as np

from strata.core.camera import Camera
from strata.core.rasterize import rasterize
from strata.render.frame import Frame
from strata.render.sampling import dynamic_colour, sample_bilinear
from strata.render.scene import Granularity, Scene, SceneObject, model_direction, object_direction

PIXEL_CHUNK = 1 << 16  # pixels whose per-pixel coefficients are held at once


def _interpolate(values: np.ndarray, corners: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Σ_i b_i values[corner_i] for vertex values (n_v, ...) and per-pixel corners (n, 3), bary (n, 3)."""
    return np.einsum("ni,ni...->n...", bary, values[corners])


def _shade_dynamic(obj: SceneObject, scene: Scene, camera: Camera, granularity: Granularity, corners: np.ndarray,
                   bary: np.ndarray) -> np.ndarray:
    model = obj.model
    uv = _interpolate(model.mesh.uvs, corners, bary).astype(np.float32)
    if granularity == "object":
        coeff = np.broadcast_to(model.coefficient_table(object_direction(obj, scene, camera)), (len(uv), sum(
            model.basis_counts)))
    elif granularity == "vertex":
        at_vertex = model.coefficient_table(model_direction(obj, scene, camera, model.mesh.positions))
        coeff = _interpolate(at_vertex, corners, bary)
    else:
        points = _interpolate(model.mesh.positions.astype(np.float64), corners, bary)
        coeff = model.coefficient_table(model_direction(obj, scene, camera, points))
    return dynamic_colour(model, uv, coeff)


def _shade_material(obj: SceneObject, scene: Scene, camera: Camera, corners: np.ndarray, bary: np.ndarray
                    ) -> np.ndarray:
    mat = obj.material
    albedo = np.broadcast_to(np.asarray(mat.colour, np.float32), (len(bary), 3))
    if mat.texture is not None:
        uv = _interpolate(obj.mesh.uvs, corners, bary).astype(np.float32)
        albedo = albedo * sample_bilinear(np.ascontiguousarray(mat.texture, np.float32), uv)
    colour = mat.ambient * np.asarray(scene.ambient, np.float32) * albedo
    if not scene.lights or (mat.diffuse == 0 and mat.specular == 0):
        return colour.astype(np.float32)
    normal = _interpolate(obj.mesh.vertex_normals().astype(np.float64), corners, bary) @ obj.rotation.T
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    world = _interpolate(obj.world_positions(), corners, bary)
    view = camera.centre - world
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    for light in scene.lights:
        l_dir = np.asarray(light.direction, np.float64)
        n_dot_l = normal @ l_dir
        lit = n_dot_l > 0
        reflected = 2 * n_dot_l[:, None] * normal - l_dir
        spec = np.where(lit, np.maximum(np.einsum("ni,ni->n", reflected, view), 0.0) ** mat.shininess, 0.0)
        colour = colour + np.asarray(light.colour) * (mat.diffuse * albedo * np.maximum(n_dot_l, 0.0)[:, None]
                                                      + mat.specular * spec[:, None])
    return colour.astype(np.float32)


def _rasterized(scene: Scene, camera: Camera, near: float):
    """All objects' triangles rasterized together: the raster, each object's first face, and the covered pixels
    with the object that owns each."""
    offsets = np.cumsum([0, *(len(o.mesh.faces) for o in scene.objects)])
    vertex_offsets = np.cumsum([0, *(len(o.mesh.positions) for o in scene.objects)])
    positions = np.concatenate([o.world_positions() for o in scene.objects])
    faces = np.concatenate([o.mesh.faces + vo for o, vo in zip(scene.objects, vertex_offsets, strict=False)])
    raster = rasterize(positions, faces, camera, near)
    face = raster.face.reshape(-1)
    pixels = np.flatnonzero(face >= 0)
    owner = np.searchsorted(offsets, face[pixels], side="right") - 1
    return raster, offsets, pixels, owner


def _pixel_corners(raster, offset: int, obj: SceneObject, px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The covered pixels' triangle corners (n, 3) in ``obj``'s mesh and their barycentrics (n, 3)."""
    corners = obj.mesh.faces[raster.face.reshape(-1)[px] - offset]
    b12 = raster.bary.reshape(-1, 2)[px].astype(np.float64)
    return corners, np.column_stack([1.0 - b12.sum(axis=1), b12])


def render(scene: Scene, camera: Camera, granularity: Granularity = "pixel", near: float = 1e-6) -> Frame:
    """Render ``scene`` as seen by ``camera``: colour, depth and mask (see :class:`Frame`)."""
    raster, offsets, pixels, owner = _rasterized(scene, camera, near)
    colour = np.empty((camera.height, camera.width, 3), dtype=np.float32)
    colour[:] = np.asarray(scene.background, np.float32)
    flat = colour.reshape(-1, 3)
    for index, obj in enumerate(scene.objects):
        mine = pixels[owner == index]
        for chunk in range(0, len(mine), PIXEL_CHUNK):
            px = mine[chunk:chunk + PIXEL_CHUNK]
            corners, bary = _pixel_corners(raster, offsets[index], obj, px)
            flat[px] = (_shade_dynamic(obj, scene, camera, granularity, corners, bary) if obj.model is not None
                        else _shade_material(obj, scene, camera, corners, bary))
    return Frame(colour, raster.depth)


def surface_normals(scene: Scene, camera: Camera, near: float = 1e-6) -> np.ndarray:
    """The camera-frame unit normals (H, W, 3) float32 of the visible surfaces (OpenCV axes, turned toward the
    camera: n_z < 0 where the surface faces it; 0 where empty): the interpolated vertex normals, in the
    world by each object's rotation, then R n."""
    raster, offsets, pixels, owner = _rasterized(scene, camera, near)
    out = np.zeros((camera.height * camera.width, 3), np.float32)
    for index, obj in enumerate(scene.objects):
        px = pixels[owner == index]
        corners, bary = _pixel_corners(raster, offsets[index], obj, px)
        world = _interpolate(obj.mesh.vertex_normals().astype(np.float64), corners, bary) @ obj.rotation.T
        points = _interpolate(obj.world_positions(), corners, bary)
        out[px] = toward_camera(world @ camera.R.T, camera.to_camera(points))
    return out.reshape(camera.height, camera.width, 3)


def toward_camera(normals: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Camera-frame normals (n, 3) made unit and turned toward the camera (n · x_c < 0 at camera points x_c)."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return np.where((np.einsum("ni,ni->n", n, points) > 0)[:, None], -n, n).astype(np.float32)
