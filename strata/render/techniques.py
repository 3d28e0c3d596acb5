"""One name for every way to draw a frame: the CPU reference (``software``) and the GPU techniques.

:class:`FrameRenderer` makes the GPU context only when a GPU technique is asked for, so ``software`` runs on
machines without OpenGL.
"""

from __future__ import annotations

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.render import software
from strata.render.frame import Frame
from strata.render.scene import Granularity, Scene

TECHNIQUES: tuple[str, ...] = ("software", "blend", "packed", "single")


class FrameRenderer:
    """Renders frames of scenes with one technique; reuse it across frames (GPU resources stay cached)."""

    def __init__(self, technique: str, granularity: Granularity = "pixel") -> None:
        if technique not in TECHNIQUES:
            raise InputError("--technique", "technique", f"expected one of {', '.join(TECHNIQUES)}, got {technique!r}")
        self.technique, self.granularity = technique, granularity
        self._gpu = None
        if technique != "software":
            from strata.render.gpu import GpuRenderer  # needs an OpenGL context: only made when asked for

            self._gpu = GpuRenderer()

    def check(self, scene: Scene) -> None:
        """Raise :class:`InputError` (naming the GL feature) if this technique cannot draw ``scene``."""
        if self._gpu is not None:
            self._gpu.supports(scene, self.technique, self.granularity)

    def render(self, scene: Scene, camera: Camera) -> Frame:
        if self._gpu is None:
            return software.render(scene, camera, self.granularity)
        return self._gpu.render(scene, camera, self.technique, self.granularity)

    def release(self) -> None:
        if self._gpu is not None:
            self._gpu.release()
