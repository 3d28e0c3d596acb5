"""The one GLFW window helper of the interactive apps (``strata view``, ``strata edit-tracks``): an OpenGL 4.3
core window with its moderngl context, and screenshots of it.

Without a display (a headless machine) GLFW cannot start: the error says to run under Xvfb
(``xvfb-run -a strata view …``), where Mesa's llvmpipe gives the GL context.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path


@contextlib.contextmanager
def gl_window(size: tuple[int, int], title: str) -> Iterator[tuple[Any, Any, Any]]:
    """Yield ``(glfw, window, ctx)``: the glfw module, a window of ``size`` and its current moderngl context;
    GLFW is terminated on exit."""
    import glfw
    import moderngl

    if not glfw.init():
        raise InputError("display", "GLFW", "cannot open a window (no display: run under Xvfb, e.g. xvfb-run -a)")
    try:
        for hint, value in ((glfw.CONTEXT_VERSION_MAJOR, 4), (glfw.CONTEXT_VERSION_MINOR, 3),
                            (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)):
            glfw.window_hint(hint, value)
        window = glfw.create_window(size[0], size[1], title, None, None)
        if not window:
            raise InputError("display", "GL 4.3 core", "the display cannot give an OpenGL 4.3 core window")
        glfw.make_context_current(window)
        yield glfw, window, moderngl.create_context()
    finally:
        glfw.terminate()


def save_screenshot(ctx: Any, path: Path) -> Path:
    """Write the window's framebuffer (image row 0 at the top) to ``path`` as an 8-bit RGB PNG."""
    width, height = ctx.screen.size
    ctx.viewport = (0, 0, width, height)
    rows = np.frombuffer(ctx.screen.read(viewport=(0, 0, width, height), components=3), np.uint8)
    with atomic_path(path) as tmp:
        write_png(tmp, rows.reshape(height, width, 3)[::-1])  # GL's first row is the window's bottom
    return path


def run_frames(glfw: Any, window: Any, ctx: Any, draw: Callable[[int, int], None], title: Callable[[float], str],
               frames: int | None, screenshot: Path, saved: list[Path]) -> None:
    """The window's loop: ``draw(width, height)`` each frame into the framebuffer until the window closes (or
    after ``frames`` frames, saving ``screenshot`` into ``saved`` first); every half second the title becomes
    ``title(frames per second)``."""
    count, clock = 0, time.perf_counter()
    while not glfw.window_should_close(window):
        draw(*glfw.get_framebuffer_size(window))
        count += 1
        if frames is not None and count >= frames:
            saved.append(save_screenshot(ctx, screenshot))
            break
        glfw.swap_buffers(window)
        glfw.poll_events()
        elapsed = time.perf_counter() - clock
        if elapsed > 0.5:
            glfw.set_window_title(window, title(count / elapsed))
            count, clock = 0, time.perf_counter()
