"""``strata view CAPTURE --hull``: the capture's visual hull drawn live from its masks (thesis §3.2).

The hull is ray cast on the GPU each frame (:mod:`strata.render.gpu.visual_hull`), so the views that carve it
can be switched on and off while it turns. Mouse: left-drag orbits about the capture's box, the wheel zooms.
Keys: ← / → pick a view, Space turns its mask on or off, A turns every mask on, S saves a screenshot, Esc or Q
closes. The window title names the picked view, how many views carve, and the frame rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from strata.apps.viewer import Orbit
from strata.apps.window import gl_window, run_frames, save_screenshot
from strata.core.camera import Camera
from strata.render.gpu.renderer import GpuRenderer
from strata.render.gpu.visual_hull import GpuVisualHull


class HullViewerState:
    """Which views carve the hull, and the one the keys act on."""

    def __init__(self, views: int) -> None:
        self.enabled = np.ones(views, bool)
        self.current = 0

    def step(self, by: int) -> None:
        self.current = (self.current + by) % len(self.enabled)

    def toggle(self) -> None:
        self.enabled[self.current] = not self.enabled[self.current]

    def title(self, names: Sequence[str], fps: float) -> str:
        name = names[self.current] or f"view {self.current}"
        return (f"strata view --hull — {name} {'on' if self.enabled[self.current] else 'off'}, "
                f"{int(self.enabled.sum())} of {len(self.enabled)} views carve, {fps:.1f} fps")


def run_hull_viewer(cameras: Sequence[Camera], masks: Sequence[np.ndarray], box: tuple[np.ndarray, np.ndarray],
                    up: Sequence[float], size: tuple[int, int] = (960, 720), frames: int | None = None,
                    screenshot: Path | None = None) -> Path | None:
    """Open the window and run until closed (or for ``frames`` frames); returns the last screenshot's path."""
    lo, hi = (np.asarray(b, np.float64) for b in box)
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    orbit = Orbit((lo + hi) / 2, radius / math.sin(math.radians(40.0) / 2), tuple(float(v) for v in up))
    state = HullViewerState(len(cameras))
    names = [c.name for c in cameras]
    with gl_window(size, "strata view --hull") as (glfw, window, ctx):
        hull, screen = GpuVisualHull(cameras, masks, (lo, hi), ctx), GpuRenderer(ctx)
        drag = {"on": False, "x": 0.0, "y": 0.0}
        saved: list[Path] = []
        shot = screenshot or Path("strata_view.png")

        def on_button(win, button, action, mods):
            drag["on"] = button == glfw.MOUSE_BUTTON_LEFT and action == glfw.PRESS
            drag["x"], drag["y"] = glfw.get_cursor_pos(win)

        def on_move(win, x, y):
            if drag["on"]:
                orbit.drag(x - drag["x"], y - drag["y"])
            drag["x"], drag["y"] = x, y

        def on_key(win, key, scancode, action, mods):
            if action not in (glfw.PRESS, glfw.REPEAT):
                return
            if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
                glfw.set_window_should_close(win, True)
            elif key in (glfw.KEY_LEFT, glfw.KEY_RIGHT):
                state.step(1 if key == glfw.KEY_RIGHT else -1)
            elif key == glfw.KEY_SPACE:
                state.toggle()
            elif key == glfw.KEY_A:
                state.enabled[:] = True
            elif key == glfw.KEY_S:
                saved.append(save_screenshot(ctx, shot))

        glfw.set_mouse_button_callback(window, on_button)
        glfw.set_cursor_pos_callback(window, on_move)
        glfw.set_scroll_callback(window, lambda win, dx, dy: orbit.zoom(dy))
        glfw.set_key_callback(window, on_key)
        try:
            run_frames(glfw, window, ctx, lambda w, h: screen.present(hull.render(orbit.camera(w, h), state.enabled),
                                                                       ctx.screen),
                       lambda fps: state.title(names, fps), frames, shot, saved)
        finally:
            hull.release()
            screen.release()
        return saved[-1] if saved else None
