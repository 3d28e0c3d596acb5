"""``strata view``: an interactive window on a model or scene, drawn by any technique.

Mouse: left-drag orbits the camera about the scene's centre, the wheel zooms, right-drag moves the light
(its direction follows the drag across a virtual trackball). Keys: T cycles the technique, G the
granularity, S saves a screenshot, Esc or Q closes. The window title shows technique, granularity and frame
rate. With ``frames`` set, the window draws that many frames, saves ``screenshot`` and closes (for scripts
and tests; it runs under Xvfb, where Mesa's llvmpipe gives the GL context).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from strata.apps.window import gl_window, run_frames, save_screenshot
from strata.core.camera import Camera, intrinsics, look_at
from strata.render.frame_renderer import VIEWER_DETAIL, FrameRenderer
from strata.render.scene import GRANULARITIES, DirectionalLight, Granularity, Scene
from strata.render.techniques import REGISTRY


@dataclass
class Orbit:
    """A camera on a sphere about ``target``: azimuth and elevation (radians) about the world's ``up`` axis, and
    the distance. Dragging by (dx, dy) pixels turns it by ``speed`` radians per pixel."""

    target: np.ndarray
    distance: float
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    azimuth: float = 0.0
    elevation: float = 0.35
    fov_degrees: float = 40.0
    speed: float = 0.01

    @classmethod
    def framing(cls, scene: Scene) -> Orbit:
        lo, hi = scene.bounds()
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
        return cls((lo + hi) / 2, radius / math.sin(math.radians(40.0) / 2), tuple(scene.up))

    def drag(self, dx: float, dy: float) -> None:
        self.azimuth -= dx * self.speed
        self.elevation = float(np.clip(self.elevation + dy * self.speed, -1.5, 1.5))

    def zoom(self, steps: float) -> None:
        self.distance *= 0.9 ** steps

    def camera(self, width: int, height: int) -> Camera:
        up = np.asarray(self.up, np.float64) / np.linalg.norm(self.up)
        front = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
        front -= (front @ up) * up
        front /= np.linalg.norm(front)
        side = np.cross(up, front)
        ce, se = math.cos(self.elevation), math.sin(self.elevation)
        offset = ce * (math.cos(self.azimuth) * front + math.sin(self.azimuth) * side) + se * up
        focal = 0.5 * min(width, height) / math.tan(math.radians(self.fov_degrees) / 2)
        return look_at(self.target + self.distance * offset, self.target, up, intrinsics(focal, width, height),
                       width, height)


def trackball_light(light: np.ndarray, camera: Camera, dx: float, dy: float, speed: float = 0.01) -> np.ndarray:
    """The light direction turned by a drag of (dx, dy) pixels: about the camera's up axis by dx and its right
    axis by dy, so the light follows the pointer across the screen."""
    right, down = camera.R[0], camera.R[1]
    angle = speed * math.hypot(dx, dy)
    if angle == 0:
        return light
    axis = (dx * -down + dy * -right) / math.hypot(dx, dy)  # dragging right turns the light toward the right
    axis /= np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    turned = light * c + np.cross(axis, light) * s + axis * (axis @ light) * (1 - c)
    return turned / np.linalg.norm(turned)


@dataclass
class ViewerState:
    scene: Scene
    orbit: Orbit
    technique: str = "single"
    granularity: Granularity = "pixel"
    light: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.5, 0.81]))

    def lit_scene(self) -> Scene:
        lights = (DirectionalLight(self.light, self.scene.lights[0].colour if self.scene.lights else (1, 1, 1)),
                  *self.scene.lights[1:])
        return replace(self.scene, lights=lights)

    def effective_granularity(self) -> Granularity:
        """The granularity asked for where the technique (or its surface partner) does it, else object (blend
        and packed carry one coefficient vector per pass)."""
        entry = REGISTRY[self.technique]
        surface = entry if entry.kind == "surface" else REGISTRY[entry.partner]
        return self.granularity if self.granularity in surface.granularities else "object"

    def cycle_technique(self) -> None:
        names = tuple(REGISTRY)
        self.technique = names[(names.index(self.technique) + 1) % len(names)]

    def cycle_granularity(self) -> None:
        self.granularity = GRANULARITIES[(GRANULARITIES.index(self.granularity) + 1) % len(GRANULARITIES)]


def run_viewer(scene: Scene, size: tuple[int, int] = (960, 720), technique: str = "single",
               granularity: Granularity = "pixel", frames: int | None = None,
               screenshot: Path | None = None) -> Path | None:
    """Open the window and run until closed (or for ``frames`` frames); returns the last screenshot's path."""
    state = ViewerState(scene, Orbit.framing(scene), technique, granularity,
                        np.asarray(scene.lights[0].direction if scene.lights else (0.3, 0.5, 0.81), np.float64))
    with gl_window(size, "strata view") as (glfw, window, ctx):
        renderers: dict[tuple[str, str], FrameRenderer] = {}
        drag = {"button": None, "x": 0.0, "y": 0.0}
        saved: list[Path] = []
        shot = screenshot or Path("strata_view.png")

        def on_button(win, button, action, mods):
            drag["button"] = button if action == glfw.PRESS else None
            drag["x"], drag["y"] = glfw.get_cursor_pos(win)

        def on_move(win, x, y):
            dx, dy = x - drag["x"], y - drag["y"]
            drag["x"], drag["y"] = x, y
            if drag["button"] == glfw.MOUSE_BUTTON_LEFT:
                state.orbit.drag(dx, dy)
            elif drag["button"] == glfw.MOUSE_BUTTON_RIGHT:
                state.light = trackball_light(state.light, state.orbit.camera(*glfw.get_framebuffer_size(win)), dx, dy)

        def on_key(win, key, scancode, action, mods):
            if action != glfw.PRESS:
                return
            if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
                glfw.set_window_should_close(win, True)
            elif key == glfw.KEY_T:
                state.cycle_technique()
            elif key == glfw.KEY_G:
                state.cycle_granularity()
            elif key == glfw.KEY_S:
                saved.append(save_screenshot(ctx, shot))

        glfw.set_mouse_button_callback(window, on_button)
        glfw.set_cursor_pos_callback(window, on_move)
        glfw.set_scroll_callback(window, lambda win, dx, dy: state.orbit.zoom(dy))
        glfw.set_key_callback(window, on_key)
        def draw(width: int, height: int) -> None:
            granularity = state.effective_granularity()
            key = (state.technique, granularity)
            if key not in renderers:
                renderers[key] = FrameRenderer(state.technique, granularity, ctx, detail=VIEWER_DETAIL)
            renderers[key].draw(state.lit_scene(), state.orbit.camera(width, height), ctx.screen)

        run_frames(glfw, window, ctx, draw, lambda fps: f"strata view — {state.technique}, "
                   f"{state.effective_granularity()}, {fps:.1f} fps", frames, shot, saved)
        for renderer in renderers.values():
            renderer.release()
        return saved[-1] if saved else None
