"""The track editor's GLFW window: draws the state (:mod:`.state`) and maps window events to its actions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from strata.apps.track_editor.state import (
    KEYS,
    PICK_RADIUS,
    EditorInput,
    TrackEditorState,
    fit_viewport,
    window_to_image,
)
from strata.apps.window import gl_window, save_screenshot
from strata.core.errors import InputError
from strata.core.images import read_image

_SHADERS = Path(__file__).parent


def load_frame(path: Path, size: tuple[int, int] | None) -> np.ndarray:
    """A frame as uint8 H×W×3 (grey repeated, alpha dropped), checked against the tracks' frame size."""
    pixels = read_image(path)
    if size is not None and (pixels.shape[1], pixels.shape[0]) != tuple(size):
        raise InputError(path, "size", f"is {pixels.shape[1]}×{pixels.shape[0]} but the tracks are on "
                         f"{size[0]}×{size[1]} frames")
    if pixels.shape[2] == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    return np.ascontiguousarray(pixels[:, :, :3])


def run_track_editor(state: TrackEditorState, frames: list[Path], tracks_out: Path, faces_out: Path,
                     size: tuple[int, int] | None = None, draw_frames: int | None = None,
                     screenshot: Path | None = None) -> Path | None:
    """Open the editor window on ``state`` with one image per frame, and run until closed (or for
    ``draw_frames`` frames, then save ``screenshot``); S saves to ``tracks_out``/``faces_out``. Returns the
    last screenshot's path."""
    import moderngl

    if len(frames) != state.tracks.frames:
        raise InputError("frames", "count", f"{len(frames)} frame images for {state.tracks.frames} tracked frames")
    first = load_frame(frames[0], None if state.tracks.width is None else (state.tracks.width, state.tracks.height))
    image = (first.shape[1], first.shape[0])
    with gl_window(size or image, state.status()) as (glfw, window, ctx):
        ctx.enable(moderngl.PROGRAM_POINT_SIZE)
        frame_prog = ctx.program(vertex_shader=(_SHADERS / "frame.vert").read_text(),
                                 fragment_shader=(_SHADERS / "frame.frag").read_text())
        overlay = (_SHADERS / "overlay.vert").read_text()
        marker_prog = ctx.program(vertex_shader=overlay, fragment_shader=(_SHADERS / "marker.frag").read_text())
        line_prog = ctx.program(vertex_shader=overlay, fragment_shader=(_SHADERS / "line.frag").read_text())
        for prog in (marker_prog, line_prog):
            prog["image_size"] = image
        frame_prog["frame"], frame_prog["brightness"] = 0, 0.8
        full = ctx.vertex_array(frame_prog, [])
        textures: dict[int, moderngl.Texture] = {}
        saved: list[Path] = []
        shot = screenshot or Path("strata_edit_tracks.png")

        def texture(k: int):
            if k not in textures:
                pixels = first if k == 0 else load_frame(frames[k], image)
                textures[k] = ctx.texture(image, 3, pixels.tobytes(), alignment=1)
            return textures[k]

        def cursor_image(win) -> tuple[float, float, float]:
            """The pointer in image pixels, and image pixels per window (screen) pixel."""
            fb, ws = glfw.get_framebuffer_size(win), glfw.get_window_size(win)
            sx, sy = fb[0] / max(ws[0], 1), fb[1] / max(ws[1], 1)
            cx, cy = glfw.get_cursor_pos(win)
            viewport = fit_viewport(image, fb)
            x, y = window_to_image(cx * sx, cy * sy, viewport, fb, image)
            return x, y, image[0] / viewport[2] * sx

        controls = EditorInput(state, tracks_out, faces_out)
        codes = {getattr(glfw, f"KEY_{name}"): name for name in KEYS}

        def on_button(win, button, action, mods):
            if button != glfw.MOUSE_BUTTON_LEFT:
                return
            if action == glfw.PRESS:
                x, y, per_pixel = cursor_image(win)
                controls.press(x, y, PICK_RADIUS * per_pixel, glfw.get_key(win, glfw.KEY_T) == glfw.PRESS)
            else:
                controls.release()

        def on_move(win, xw, yw):
            if controls.grab is not None:
                controls.drag(*cursor_image(win)[:2])

        def on_key(win, key, scancode, action, mods):
            if action not in (glfw.PRESS, glfw.REPEAT) or key not in codes:
                return
            outcome = controls.key(codes[key])
            if outcome == "quit":
                glfw.set_window_should_close(win, True)
            elif outcome == "screenshot":
                saved.append(save_screenshot(ctx, shot))
                state.message = f"screenshot {shot}"

        glfw.set_mouse_button_callback(window, on_button)
        glfw.set_cursor_pos_callback(window, on_move)
        glfw.set_scroll_callback(window, lambda win, dx, dy: controls.scroll(dy))
        glfw.set_key_callback(window, on_key)
        count, title = 0, ""
        while not glfw.window_should_close(window):
            _draw(ctx, state, texture(state.frame), full, marker_prog, line_prog, image)
            count += 1
            if state.status() != title:
                title = state.status()
                glfw.set_window_title(window, title)
            if draw_frames is not None and count >= draw_frames:
                saved.append(save_screenshot(ctx, shot))
                break
            glfw.swap_buffers(window)
            if draw_frames is None:
                glfw.wait_events_timeout(0.05)
            else:
                glfw.poll_events()
        if state.modified:
            print(f"closed with unsaved edits (S saves to {tracks_out})")
        for t in textures.values():
            t.release()
        return saved[-1] if saved else None


def _draw(ctx, state: TrackEditorState, texture, full, marker_prog, line_prog, image: tuple[int, int]) -> None:
    import moderngl

    ctx.screen.use()
    fb = ctx.screen.size
    ctx.viewport = (0, 0, *fb)
    ctx.clear(0.1, 0.1, 0.1)
    ctx.viewport = fit_viewport(image, fb)
    texture.use(0)
    full.render(moderngl.TRIANGLES, vertices=3)
    for prog, data, mode in ((line_prog, state.line_vertices(), moderngl.LINES),
                             (marker_prog, state.marker_vertices(), moderngl.POINTS)):
        if not len(data):
            continue
        buffer = ctx.buffer(np.ascontiguousarray(data).tobytes())
        vao = ctx.vertex_array(prog, [(buffer, "2f 3f 1f", "position", "colour", "size")])
        vao.render(mode)
        vao.release()
        buffer.release()
