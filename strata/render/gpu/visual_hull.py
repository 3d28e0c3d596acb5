"""A live visual hull on the GPU: the silhouettes' intersection drawn per pixel from the masks (thesis §3.2).

The image-based visual hull (Matusik et al., "Image-based visual hulls", SIGGRAPH 2000; on graphics hardware,
Li, Magnor and Seidel, "Hardware-accelerated visual hull reconstruction and rendering", GI 2003) needs no
mesh: the hull's surface seen by a new camera is, per pixel, the first point along the pixel's ray that every
view's silhouette cone contains. Here one full-screen pass (``visual_hull.frag``) does that for each pixel:

* the ray X(t) = C + t d (d = Rᵀ K⁻¹ (x, y, 1), camera z 1 per unit t) is clipped to the capture's box;
* ``samples`` points along it are tested in order. X is inside when no enabled view that sees it has it on a
  background pixel: the view's P = K [R | t] projects it to u (in front of the camera, inside the image), and
  the mask's nearest texel at u must be set. A view that does not see X does not carve it — the rule of the
  marching-intersections hull (:mod:`strata.capture.marching_intersections`);
* the first inside sample is refined by ``refinements`` bisections against the last outside one; its t is
  the camera z. Shading: Lambert (ambient a) with the normal of the hit points' screen-space derivatives.

Every view's mask is one layer of an R8 texture array (padded to the largest mask), so views can be turned
off and on per frame (:meth:`GpuVisualHull.render`'s ``enabled``) at no upload cost; the cost per pixel is
samples × views texel fetches at most.
"""

from __future__ import annotations

from collections.abc import Sequence

import moderngl
import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.render.frame import Frame
from strata.render.gpu.base import GpuBase
from strata.render.gpu.context import column_major, require, set_uniforms

# 96 samples and 12 bisections: on the 48-view turntable the silhouettes agree with the MI hull at IoU ≥ 0.9989
# (256 samples: 0.9993, 48: 0.9982), and a sample costs samples × views texel fetches at most.
SAMPLES, REFINEMENTS, AMBIENT = 96, 12, 0.2


class GpuVisualHull(GpuBase):
    """The visual hull of ``masks`` (boolean, one per camera) inside the box ``lo``–``hi``, drawn from any
    camera on a moderngl context (its own headless one by default, or a window's)."""

    def __init__(self, cameras: Sequence[Camera], masks: Sequence[np.ndarray], box: tuple[np.ndarray, np.ndarray],
                 ctx: moderngl.Context | None = None, samples: int = SAMPLES, refinements: int = REFINEMENTS):
        super().__init__(ctx)
        if len(cameras) != len(masks) or not cameras:
            raise InputError("masks", "count", f"{len(masks)} masks for {len(cameras)} cameras")
        require("visual hull", "GL_MAX_ARRAY_TEXTURE_LAYERS", len(masks), self.limits.max_array_texture_layers,
                "one layer per view")
        self.views, self.samples, self.refinements = len(cameras), samples, refinements
        self.box = tuple(np.asarray(b, np.float64) for b in box)
        h = max(m.shape[0] for m in masks)
        w = max(m.shape[1] for m in masks)
        stack = np.zeros((len(masks), h, w), np.uint8)
        for i, (camera, mask) in enumerate(zip(cameras, masks, strict=True)):
            if mask.shape != (camera.height, camera.width):
                raise InputError("masks", f"mask {i}", f"{mask.shape[1]}×{mask.shape[0]} for a "
                                 f"{camera.width}×{camera.height} camera")
            stack[i, :mask.shape[0], :mask.shape[1]] = np.where(mask, 255, 0)
        self.make_current()
        self._masks = self.ctx.texture_array((w, h, len(masks)), 1, stack.tobytes())
        self._masks.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._rows = np.zeros((len(cameras), 4, 4), np.float32)
        for i, camera in enumerate(cameras):
            self._rows[i, :3] = camera.P
            self._rows[i, 3] = (camera.width, camera.height, 1.0, 0.0)
        self._ssbo = self.ctx.buffer(self._rows.tobytes())
        self._target = self.float_target(attachments=2)
        self._vao = self.ctx.vertex_array(self.program("encode.vert", "visual_hull.frag"), [])

    def render(self, camera: Camera, enabled: Sequence[bool] | None = None,
               light: np.ndarray | None = None) -> Frame:
        """The hull as ``camera`` sees it, carved by the ``enabled`` views (default all): Lambert-shaded colour
        and camera z (+∞ where the ray misses it)."""
        self.make_current()
        on = np.ones(self.views, bool) if enabled is None else np.asarray(enabled, bool)
        if on.shape != (self.views,):
            raise ValueError(f"enabled: expected {self.views} flags, got shape {on.shape}")
        self._rows[:, 3, 2] = on
        self._ssbo.write(self._rows.tobytes())
        light = -camera.R[2] if light is None else np.asarray(light, np.float64)
        prog = self.program("encode.vert", "visual_hull.frag")
        _, fbo = self._target.of(camera.width, camera.height)
        fbo.use()
        self.ctx.viewport = (0, 0, camera.width, camera.height)  # a window's pass may have left its own
        fbo.clear(0.0, 0.0, 0.0, 1.0)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND | moderngl.CULL_FACE)
        self._ssbo.bind_to_storage_buffer(0)
        self._masks.use(0)
        set_uniforms(prog, masks=0, n_views=self.views, pixel_to_dir=column_major(camera.R.T @ np.linalg.inv(camera.K)),
                     origin=camera.centre, box_lo=self.box[0], box_hi=self.box[1], samples=self.samples,
                     refinements=self.refinements, light=light / np.linalg.norm(light), ambient=AMBIENT)
        self._vao.render(moderngl.TRIANGLES, vertices=3)
        h, w = camera.height, camera.width
        colour = np.frombuffer(fbo.read(attachment=0, components=4, dtype="f4"), np.float32).reshape(h, w, 4)
        depth = np.frombuffer(fbo.read(attachment=1, components=4, dtype="f4"), np.float32).reshape(h, w, 4)[..., 0]
        return Frame(np.ascontiguousarray(colour[..., :3]), np.where(depth > 0, depth, np.inf).astype(np.float32))

    def release_resources(self) -> None:
        for obj in (self._vao, self._ssbo, self._masks):
            obj.release()
