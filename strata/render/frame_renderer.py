"""The one front every caller draws frames through: a scene and a camera → a :class:`Frame`, with any
registered technique (:mod:`strata.render.techniques`).

A scene's objects split by what they are: surface objects (ordinary and dynamic-textured meshes) go to the
surface technique, displaced objects (``SceneObject.displacement``) to the displacement technique, each the
one asked for or its partner. Each displaced object is cast in its own model frame (a similarity transform is
folded into the camera, :meth:`~strata.render.scene.SceneObject.camera_in_model_frame`) and shaded by its
normal map under the scene's first light, Lambert with ambient a (thesis ch. 5 draws its maps so):

    c = ρ (a + (1 − a) max(n·l, 0)),   ρ = 0.8, a = 0.15   (c = ρ a without a light).

A displaced object with a dynamic texture over its base (``SceneObject.model`` too: the three tiers of thesis
§6.2, macro base, meso displacement, micro appearance) is coloured instead by that texture at the hit's uv,
its coefficients looked up at the light's model-frame direction (a relightable texture) or, per pixel, at the
direction from the hit point to the camera (a view-dependent one). ``tetra`` blends it in its ray-casting
fragment (one pass); for the other casters :func:`appearance_at_hits` does it on the CPU, the reference.

Frames then meet by depth per pixel (:func:`strata.render.frame.nearest`), so a displaced surface hides and
is hidden by the other objects where it is nearer or farther. All GPU techniques of one renderer share one GL
context (a window's, when one is given). ``raster`` draws displaced objects as their plain base meshes.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.render import software
from strata.render.displacement_volume import DisplacedFrame, DisplacementCaster, HitAppearance, shade
from strata.render.frame import Frame, nearest
from strata.render.sampling import dynamic_colour
from strata.render.scene import Granularity, Scene, SceneObject
from strata.render.techniques import technique

ALBEDO, AMBIENT = 0.8, 0.15


VIEWER_DETAIL = 1.0  # pixels: the level-of-detail tolerance of interactive views (strata view, bench)


class FrameRenderer:
    """Renders frames of scenes with one technique; reuse it across frames (GPU resources stay cached).

    The GL context is made only when a GPU technique is first needed (or ``ctx`` is used), so the CPU
    techniques run on machines without OpenGL.
    """

    def __init__(self, name: str, granularity: Granularity = "pixel", ctx: moderngl.Context | None = None,
                 detail: float | None = None) -> None:
        """``detail``: the GPU surface renderer's level-of-detail tolerance in pixels (None: full meshes)."""
        chosen = technique(name)
        self.detail = detail
        self.technique, self.granularity = name, granularity
        self.surface = chosen if chosen.kind == "surface" else technique(chosen.partner)
        self.displacement = None if name == "raster" else (
            chosen if chosen.kind == "displacement" else technique(chosen.partner))
        self._ctx, self._own_ctx = ctx, False
        self._gpu = None
        self._caster: DisplacementCaster | None = None

    # -- public API -------------------------------------------------------------------------------

    def check(self, scene: Scene, source: object = "scene") -> None:
        """Raise :class:`InputError` if this technique cannot draw ``scene`` (read from ``source``): naming the GL
        feature, or the displaced object whose map the displacement caster refuses (its class's ``check_map``:
        ``planar`` draws one rectangle displaced along one normal, not a relief of ``strata relief build``)."""
        if self.displacement is not None:
            check_map = getattr(self.displacement.caster_class(), "check_map", None)
            for i, obj in enumerate(scene.objects):
                if check_map is None or obj.displacement is None:
                    continue
                try:
                    check_map(obj.displacement)
                except InputError as exc:
                    alone = len(scene.objects) == 1 and obj.name and obj.name == Path(str(source)).name
                    where = "" if alone else f"objects[{i}]" + (f" ({obj.name})" if obj.name else "") + "."
                    raise InputError(source, f"{where}base", f"--technique {self.displacement.name} {exc.message}"
                                     ) from None
        surface = self._surface_scene(scene)
        if surface is not None and self.surface.gpu:
            self._surface_gpu().supports(surface, self._gpu_name(), self.granularity)

    def render(self, scene: Scene, camera: Camera, normals: bool = False) -> Frame:
        """The scene as ``camera`` sees it: linear RGB colour and camera z (+∞ where empty); with ``normals``
        also the camera-frame normal map (surfaces: their interpolated normals, found by the CPU rasterizer
        whatever the technique; displaced objects: the normal map at the caster's hits)."""
        scene.validated()
        surface = self._surface_scene(scene)
        h, w = camera.height, camera.width
        if surface is None:
            first = Frame(np.broadcast_to(np.asarray(scene.background, np.float32), (h, w, 3)).copy(),
                          np.full((h, w), np.inf, np.float32), np.zeros((h, w, 3), np.float32) if normals else None)
        else:
            first = self._render_surface(surface, camera)
            if normals:
                first = replace(first, normal=software.surface_normals(surface, camera))
        frames = [first]
        if self.displacement is not None:
            frames += [self._render_displaced(obj, scene, camera, normals) for obj in scene.objects
                       if obj.displacement is not None]
        return frames[0] if len(frames) == 1 else nearest(frames)

    def draw(self, scene: Scene, camera: Camera, framebuffer: moderngl.Framebuffer) -> None:
        """Draw the frame into ``framebuffer`` (a window of this renderer's context), sRGB-encoded."""
        gpu = self._surface_gpu()
        surface = self._surface_scene(scene)
        if self.surface.gpu and surface is scene:  # nothing to compose: straight from the offscreen target
            gpu.draw(scene, camera, self._gpu_name(), self.granularity, framebuffer)
        else:
            gpu.present(self.render(scene, camera), framebuffer)

    def release(self) -> None:
        for part in (self._caster, self._gpu):
            if part is not None:
                part.release()
        self._caster = self._gpu = None
        if self._own_ctx:
            self._ctx.release()
            self._ctx, self._own_ctx = None, False

    # -- internals --------------------------------------------------------------------------------

    def _gpu_name(self) -> str:
        return "single" if self.surface.name == "raster" else self.surface.name

    def _context(self) -> moderngl.Context:
        if self._ctx is None:
            from strata.render.gpu.context import create_context  # needs OpenGL: only made when asked for

            self._ctx, self._own_ctx = create_context(), True
        return self._ctx

    def _surface_gpu(self):
        if self._gpu is None:
            from strata.render.gpu.renderer import GpuRenderer

            self._gpu = GpuRenderer(self._context(), detail=self.detail)
        return self._gpu

    def _surface_scene(self, scene: Scene) -> Scene | None:
        """The scene of the objects the surface technique draws (``scene`` itself when that is all), or None."""
        if self.displacement is None:  # raster: displaced objects as their plain base meshes
            objects = tuple(replace(o, displacement=None) if o.displacement is not None else o for o in scene.objects)
        else:
            objects = tuple(o for o in scene.objects if o.displacement is None)
        if not objects:
            return None
        # SceneObject compares by identity (eq=False): equal tuples hold the very same objects
        return scene if objects == scene.objects else replace(scene, objects=objects)

    def _render_surface(self, scene: Scene, camera: Camera) -> Frame:
        if not self.surface.gpu:
            return software.render(scene, camera, self.granularity)
        return self._surface_gpu().render(scene, camera, self._gpu_name(), self.granularity)

    def _render_displaced(self, obj: SceneObject, scene: Scene, camera: Camera, normals: bool = False) -> Frame:
        if self._caster is None:
            entry = self.displacement
            self._caster = entry.caster_class()(self._context() if entry.gpu else None)
        model_camera, scale = obj.camera_in_model_frame(camera)
        appearance = None
        if obj.model is not None:
            light = obj.to_model_direction(scene.lights[0].direction) if scene.lights else np.array([0.0, 0.0, 1.0])
            appearance = HitAppearance(obj.model, light)
        cast = self._caster.cast(obj.displacement, model_camera, appearance)
        colour = np.full((camera.height, camera.width, 3), ALBEDO * AMBIENT, np.float32)
        if cast.colour is not None:  # blended by the caster, in its ray-casting pass
            colour = cast.colour.copy()
        elif obj.model is not None:
            colour[cast.mask] = appearance_at_hits(obj, scene, model_camera, cast)
        elif scene.lights:
            light = obj.to_model_direction(scene.lights[0].direction)
            colour += (1 - AMBIENT) * shade(cast, light, ALBEDO)
        colour[~cast.mask] = np.asarray(scene.background, np.float32)
        normal = None
        if normals:  # the hits' normals are in the model frame: world by the object's rotation, then R n
            mask = cast.mask
            normal = np.zeros((camera.height, camera.width, 3), np.float32)
            rays = pixel_rays(camera, mask)
            normal[mask] = software.toward_camera(cast.normal[mask].astype(np.float64) @ obj.rotation.T
                                                  @ camera.R.T, rays)
        return Frame(colour, (cast.depth * scale).astype(np.float32), normal)


def pixel_rays(camera: Camera, mask: np.ndarray) -> np.ndarray:
    """Camera-frame rays K⁻¹ (u, v, 1) (n, 3), z = 1, through the centres of ``mask``'s pixels in row-major
    order: a hit at camera z d lies at d times its ray."""
    rows, cols = np.nonzero(mask)
    return np.stack([cols, rows, np.ones_like(cols)], axis=1) @ np.linalg.inv(camera.K).T


def appearance_at_hits(obj: SceneObject, scene: Scene, model_camera: Camera, cast: DisplacedFrame) -> np.ndarray:
    """A three-tier object's colour (n, 3) at the hit pixels of ``cast`` (seen by ``model_camera`` in the model
    frame): its dynamic texture at each hit's uv, the coefficients at the scene's first light ("light") or at the
    direction from the hit point to the camera ("view", per pixel)."""
    model, mask = obj.model, cast.mask
    if model.parameter == "light":
        one = model.coefficient_table(obj.to_model_direction(scene.lights[0].direction))
        coeff = np.broadcast_to(one, (int(mask.sum()), one.shape[1]))
    else:
        rays = pixel_rays(model_camera, mask)
        points = (rays * cast.depth[mask][:, None].astype(np.float64) - model_camera.t) @ model_camera.R
        towards = model_camera.centre - points
        coeff = model.coefficient_table(towards / np.linalg.norm(towards, axis=1, keepdims=True))
    return dynamic_colour(model, cast.uv[mask], coeff)
