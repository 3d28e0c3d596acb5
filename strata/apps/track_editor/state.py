"""The track editor's state and input mapping, without a window: one method per editing action (tested
headless), and the pointer / key → action mapping the window feeds (:mod:`.window`)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from strata.capture.tracks import Tracks, write_tracks
from strata.core.errors import InputError
from strata.model import triangulation as tri

PICK_RADIUS = 12.0  # window pixels
MARKER, SELECTED_MARKER = 7.0, 13.0
COLOURS = {"point": (0.2, 1.0, 0.2), "selected": (1.0, 0.1, 1.0), "clicked": (0.1, 0.9, 1.0),
           "edge": (1.0, 0.55, 0.1), "triangle": (1.0, 0.1, 1.0), "trail": (1.0, 1.0, 0.2),
           "reprojection": (1.0, 1.0, 1.0)}


def frame_number(path: Path) -> tuple:
    """Sort key ordering frame files by the numbers in their names (``seq2`` before ``seq10``)."""
    # isdecimal, not isdigit: a superscript "²" is a digit that int() refuses (and \d does not split off)
    return tuple((0, int(t), "") if t.isdecimal() else (1, 0, t) for t in re.split(r"(\d+)", path.name) if t)


@dataclass
class TrackEditorState:
    """The tracks and faces being edited, the current frame and selections; one method per editor action.

    Each action sets :attr:`message` (shown in the status line): what it did, or why it was refused. Refused
    edits leave the tracks and faces as they were.
    """

    tracks: Tracks
    faces: np.ndarray
    frame: int = 0
    selected: int | None = None
    selected_triangle: int | None = None
    clicked: list[int] = field(default_factory=list)
    last_click: tuple[float, float] | None = None
    on_current_frame: bool = True  # draw and pick the triangulation at this frame's positions, not the mean
    show_trail: bool = True
    colour_by_residual: bool = False
    residuals: np.ndarray | None = None  # per point, px RMS over its frames, after the last rerun
    residual_rms: float | None = None
    reprojection: tuple[np.ndarray, np.ndarray] | None = None  # M×N x, y predicted by the last rerun
    stale: bool = False  # tracks edited since the last rerun
    modified: bool = False
    message: str = ""
    frame_names: tuple[str, ...] = ()  # the frames' file names, for the status line

    def __post_init__(self) -> None:
        self.faces = tri.validate_faces(self.faces, self.tracks.points)

    # --- what is shown -------------------------------------------------------------------------------------
    def positions(self, frame: int | None = None) -> np.ndarray:
        """(N, 2) positions in ``frame`` (default the current one), NaN where lost."""
        k = self.frame if frame is None else frame
        return np.stack([self.tracks.x[k], self.tracks.y[k]], axis=1)

    def mean_positions(self) -> np.ndarray:
        return tri.mean_positions(self.tracks)

    def mesh_positions(self) -> np.ndarray:
        """Where the triangulation is drawn and picked: this frame's positions, or the mean (M toggles)."""
        return self.positions() if self.on_current_frame else self.mean_positions()

    def status(self) -> str:
        name = f" {self.frame_names[self.frame]}" if len(self.frame_names) == self.tracks.frames else ""
        parts = [f"frame {self.frame}/{self.tracks.frames}{name}",
                 f"{int(self.tracks.visible[self.frame].sum())}/{self.tracks.points} points",
                 f"selected {self.selected if self.selected is not None else '-'}",
                 f"{len(self.faces)} triangles"
                 + (f" (triangle {self.selected_triangle})" if self.selected_triangle is not None else "")]
        if self.residual_rms is not None:
            parts.append(f"rms {self.residual_rms:.3f} px" + (" (stale)" if self.stale else ""))
        text = "strata edit-tracks — " + " · ".join(parts) + (" *" if self.modified else "")
        return text + (f" — {self.message}" if self.message else "")

    # --- frames --------------------------------------------------------------------------------------------
    def set_frame(self, k: int) -> None:
        self.frame = int(np.clip(k, 0, self.tracks.frames - 1))

    def step_frame(self, steps: int) -> None:
        self.set_frame(self.frame + steps)

    # --- selection -----------------------------------------------------------------------------------------
    def select_nearest(self, x: float, y: float, radius: float = PICK_RADIUS) -> int | None:
        """Select the point tracked in this frame nearest (x, y) image px, within ``radius``; remember it for
        A. A click away from every point clears the selection."""
        self.last_click = (float(x), float(y))
        d = np.hypot(self.tracks.x[self.frame] - x, self.tracks.y[self.frame] - y)
        d[~np.isfinite(d)] = np.inf
        p = int(np.argmin(d)) if len(d) else 0
        if not len(d) or d[p] > radius:
            self.selected = None
            self.message = "no point here"
            return None
        self.selected = p
        self.clicked = [*[c for c in self.clicked if c != p], p][-3:]
        self.message = f"point {p}"
        return p

    def select_triangle(self, x: float, y: float) -> int | None:
        """Select the triangle under (x, y) at :meth:`mesh_positions`."""
        self.last_click = (float(x), float(y))
        self.selected_triangle = tri.triangle_at(self.faces, self.mesh_positions(), x, y)
        self.message = "no triangle here" if self.selected_triangle is None else \
            f"triangle {self.selected_triangle}: {self.faces[self.selected_triangle].tolist()}"
        return self.selected_triangle

    # --- edits ---------------------------------------------------------------------------------------------
    def _edited(self, message: str) -> None:
        self.modified, self.stale, self.message = True, self.residual_rms is not None, message

    def delete_selected(self) -> bool:
        """Delete the selected track and every triangle using it."""
        if self.selected is None:
            self.message = "select a point to delete"
            return False
        p = self.selected
        before = len(self.faces)
        self.tracks, self.faces = tri.delete_point(self.tracks, self.faces, p)
        if self.residuals is not None:
            self.residuals = np.delete(self.residuals, p)
            self.reprojection = tuple(np.delete(a, p, axis=1) for a in self.reprojection)
        self.clicked = [c - (c > p) for c in self.clicked if c != p]
        self.selected, self.selected_triangle = None, None
        self._edited(f"deleted track {p} and {before - len(self.faces)} triangles")
        return True

    def move_selected(self, x: float, y: float) -> bool:
        """Move the selected point to (x, y) in the current frame only (kept inside the frame)."""
        if self.selected is None:
            self.message = "select a point to move"
            return False
        p, k = self.selected, self.frame
        if not self.tracks.visible[k, p]:
            self.message = f"point {p} is lost in frame {k}"
            return False
        if self.tracks.width is not None and self.tracks.height is not None:
            x = float(np.clip(x, -0.5, self.tracks.width - 0.5))
            y = float(np.clip(y, -0.5, self.tracks.height - 0.5))
        xs, ys = self.tracks.x.copy(), self.tracks.y.copy()
        xs[k, p], ys[k, p] = x, y
        self.tracks = Tracks(xs, ys, self.tracks.width, self.tracks.height, self.tracks.files)
        self._edited(f"moved point {p} to ({x:.1f}, {y:.1f}) in frame {k}")
        return True

    def _apply(self, edit, done: str) -> bool:
        try:
            faces = edit()
        except InputError as exc:
            self.message = exc.message
            return False
        self.faces = faces
        self.selected_triangle = None
        self._edited(done)
        return True

    def flip_nearest(self, x: float | None = None, y: float | None = None) -> bool:
        """Flip the edge nearest (x, y) (default the last click) at :meth:`mesh_positions`."""
        if x is None or y is None:
            if self.last_click is None:
                self.message = "click near an edge to flip"
                return False
            x, y = self.last_click
        edge = tri.nearest_edge(self.faces, self.mesh_positions(), x, y)
        if edge is None:
            self.message = "no edge to flip"
            return False
        a, b = edge
        return self._apply(lambda: tri.flip_edge(self.faces, a, b, self.mean_positions()), f"flipped edge {a}–{b}")

    def add_from_clicks(self) -> bool:
        """Add the triangle of the last three clicked points."""
        if len(self.clicked) < 3:
            self.message = f"click three points to add a triangle ({len(self.clicked)} so far)"
            return False
        a, b, c = self.clicked
        if self._apply(lambda: tri.add_triangle(self.faces, a, b, c, self.mean_positions()),
                       f"added triangle {a}, {b}, {c}"):
            self.clicked = []
            return True
        return False

    def delete_selected_triangle(self) -> bool:
        if self.selected_triangle is None:
            self.message = "select a triangle (click inside it with T held) to delete"
            return False
        f = self.selected_triangle
        return self._apply(lambda: tri.delete_triangle(self.faces, f), f"deleted triangle {f}")

    def rerun(self) -> bool:
        """Rerun the robust orthographic factorization on the edited tracks; keep each point's reprojection
        x = s·R[:2]·X + t in every frame and its RMS residual over the frames where it is tracked."""
        try:
            from strata.capture.factorization import factorize
        except ImportError:
            self.message = "factorization not available"
            return False
        try:
            result = factorize(self.tracks, model="orthographic", robust=True)
        except InputError as exc:
            self.message = f"factorization failed: {exc.message}"
            return False
        R = np.asarray(result.rotations, np.float64)[:, :2, :]  # M×2×3
        proj = (np.asarray(result.scales, np.float64)[:, None, None] * np.einsum("mij,nj->min", R,
                np.asarray(result.points, np.float64)) + np.asarray(result.translations, np.float64)[:, :, None])
        px, py = proj[:, 0, :], proj[:, 1, :]
        vis = self.tracks.visible
        err2 = np.where(vis, (px - self.tracks.x) ** 2 + (py - self.tracks.y) ** 2, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.residuals = np.sqrt(err2.sum(0) / vis.sum(0))
        self.reprojection = (px, py)
        self.residual_rms = float(result.residual_rms)
        self.stale = False
        inliers = np.asarray(getattr(result, "inliers", np.ones(self.tracks.points, bool)), bool)
        self.message = (f"factorized: rms {self.residual_rms:.3f} px, {int(inliers.sum())}/{len(inliers)} inliers,"
                        f" worst point {int(np.nanargmax(self.residuals))} ({np.nanmax(self.residuals):.2f} px)")
        return True

    def save(self, tracks_path: Path, faces_path: Path) -> tuple[Path, Path]:
        """Write the edited tracks and faces, each atomically."""
        write_tracks(tracks_path, self.tracks)
        tri.write_faces(faces_path, self.faces, self.tracks.points)
        self.modified = False
        self.message = f"saved {tracks_path} and {faces_path}"
        return Path(tracks_path), Path(faces_path)

    # --- toggles -------------------------------------------------------------------------------------------
    def toggle_mesh_positions(self) -> None:
        self.on_current_frame = not self.on_current_frame
        self.message = "triangulation on this frame's positions" if self.on_current_frame else \
            "triangulation on mean positions"

    def toggle_trail(self) -> None:
        self.show_trail = not self.show_trail

    def toggle_residual_colours(self) -> None:
        if self.residuals is None:
            self.message = "rerun (R) first to colour by residual"
            return
        self.colour_by_residual = not self.colour_by_residual

    # --- what to draw (image pixels; the window maps them) -------------------------------------------------
    def marker_vertices(self) -> np.ndarray:
        """(K, 6) float32 rows x, y, r, g, b, size: one marker per point tracked in this frame, the selected one
        last (so drawn on top), then the last rerun's reprojections."""
        pos = self.positions()
        vis = np.flatnonzero(np.isfinite(pos).all(axis=1))
        colour = np.tile(COLOURS["point"], (self.tracks.points, 1))
        if self.colour_by_residual and self.residuals is not None:
            scale = max(3.0 * (self.residual_rms or 0.0), 1e-9)
            t = np.clip(np.nan_to_num(self.residuals / scale, nan=1.0), 0.0, 1.0)[:, None]
            colour = (1 - t) * np.array([0.1, 1.0, 0.1]) + t * np.array([1.0, 0.1, 0.1])
        colour[self.clicked] = COLOURS["clicked"]
        size = np.full(self.tracks.points, MARKER)
        rows = [np.column_stack([pos[vis], colour[vis], size[vis]])]
        if self.reprojection is not None:
            rx, ry = self.reprojection[0][self.frame], self.reprojection[1][self.frame]
            ok = np.flatnonzero(np.isfinite(rx) & np.isfinite(ry))
            rows.insert(0, np.column_stack([rx[ok], ry[ok], np.tile(COLOURS["reprojection"], (len(ok), 1)),
                                            np.full(len(ok), 4.0)]))
        if self.selected is not None and np.isfinite(pos[self.selected]).all():
            rows.append([[*pos[self.selected], *COLOURS["selected"], SELECTED_MARKER]])
        return np.vstack(rows).astype(np.float32)

    def line_vertices(self) -> np.ndarray:
        """(2L, 6) float32 line-segment endpoints x, y, r, g, b, 1: the triangulation's edges (those with both
        ends placed), the selected triangle, the selected track's trail."""
        pos = self.mesh_positions()
        segments, colours = [], []
        if len(self.faces):
            edges = np.array(sorted({(min(a, b), max(a, b)) for f in self.faces.tolist()
                                     for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}), np.int64)
            ok = np.isfinite(pos[edges]).all(axis=(1, 2))
            segments.append(pos[edges[ok]].reshape(-1, 2))
            colours.append(np.tile(COLOURS["edge"], (2 * int(ok.sum()), 1)))
        if self.selected_triangle is not None:
            f = self.faces[self.selected_triangle]
            ends = pos[[f[0], f[1], f[1], f[2], f[2], f[0]]]
            if np.isfinite(ends).all():
                segments.append(ends)
                colours.append(np.tile(COLOURS["triangle"], (6, 1)))
        if self.show_trail and self.selected is not None:
            trail = np.stack([self.tracks.x[:, self.selected], self.tracks.y[:, self.selected]], axis=1)
            ok = np.isfinite(trail).all(axis=1)
            pairs = np.flatnonzero(ok[:-1] & ok[1:])
            if len(pairs):
                segments.append(np.stack([trail[pairs], trail[pairs + 1]], axis=1).reshape(-1, 2))
                colours.append(np.tile(COLOURS["trail"], (2 * len(pairs), 1)))
        if not segments:
            return np.zeros((0, 6), np.float32)
        xy, rgb = np.vstack(segments), np.vstack(colours)
        return np.column_stack([xy, rgb, np.ones(len(xy))]).astype(np.float32)


#: Key names (GLFW's ``KEY_<name>``) and the editor action each runs.
KEYS: dict[str, str] = {
    "RIGHT": "next frame", "LEFT": "previous frame", "HOME": "first frame", "END": "last frame",
    "DELETE": "delete the selected track", "BACKSPACE": "delete the selected track",
    "F": "flip the edge nearest the last click", "A": "add a triangle from the last three clicked points",
    "X": "delete the selected triangle", "R": "rerun the factorization", "C": "colour points by residual",
    "M": "triangulation on this frame / mean positions", "L": "show the selected track's trail",
    "S": "save tracks and faces", "P": "save a screenshot", "ESCAPE": "close", "Q": "close",
}


@dataclass
class EditorInput:
    """Turns the window's events (already in image pixels) into :class:`TrackEditorState` actions: a press
    selects (a triangle with T held) and grabs the point it hits, a drag moves the grabbed point by the
    pointer's motion (so a click never jumps it onto the pointer), keys run :data:`KEYS`. :meth:`key` returns
    ``"quit"`` or ``"screenshot"`` for the two actions the window itself does, else None."""

    state: TrackEditorState
    tracks_out: Path
    faces_out: Path
    grab: tuple[int, float, float] | None = None  # point, its offset from the pointer

    def press(self, x: float, y: float, radius: float = PICK_RADIUS, triangle: bool = False) -> None:
        self.grab = None
        if triangle:
            self.state.select_triangle(x, y)
        elif (p := self.state.select_nearest(x, y, radius)) is not None:
            self.grab = (p, self.state.tracks.x[self.state.frame, p] - x, self.state.tracks.y[self.state.frame, p] - y)

    def drag(self, x: float, y: float) -> None:
        if self.grab is not None and self.grab[0] == self.state.selected:
            self.state.move_selected(x + self.grab[1], y + self.grab[2])

    def release(self) -> None:
        self.grab = None

    def scroll(self, dy: float) -> None:
        """The wheel: down (negative) is the next frame."""
        self.state.step_frame(-1 if dy > 0 else 1 if dy < 0 else 0)

    def key(self, name: str) -> str | None:
        s = self.state
        if name not in KEYS:
            return None
        self.grab = None
        if name in ("ESCAPE", "Q"):
            return "quit"
        if name == "P":
            return "screenshot"
        if name == "S":
            try:
                s.save(self.tracks_out, self.faces_out)
            except (InputError, OSError) as exc:
                s.message = f"not saved: {exc}"
            return None
        {"RIGHT": lambda: s.step_frame(1), "LEFT": lambda: s.step_frame(-1), "HOME": lambda: s.set_frame(0),
         "END": lambda: s.set_frame(s.tracks.frames - 1), "DELETE": s.delete_selected,
         "BACKSPACE": s.delete_selected, "F": s.flip_nearest, "A": s.add_from_clicks,
         "X": s.delete_selected_triangle, "R": s.rerun, "C": s.toggle_residual_colours,
         "M": s.toggle_mesh_positions, "L": s.toggle_trail}[name]()
        return None


def fit_viewport(image: tuple[int, int], window: tuple[int, int]) -> tuple[int, int, int, int]:
    """The largest (x, y, width, height) GL viewport of the image's aspect centred in the window (y up)."""
    scale = min(window[0] / image[0], window[1] / image[1])
    w, h = max(1, round(image[0] * scale)), max(1, round(image[1] * scale))
    return (window[0] - w) // 2, (window[1] - h) // 2, w, h


def window_to_image(xw: float, yw: float, viewport: tuple[int, int, int, int], window: tuple[int, int],
                    image: tuple[int, int]) -> tuple[float, float]:
    """A framebuffer position (pixels from the top-left corner) as image pixel coordinates (centres at
    integers)."""
    x0, y0, w, h = viewport
    top = window[1] - (y0 + h)  # the viewport's top edge, counted from the window's top
    return (xw - x0) * image[0] / w - 0.5, (yw - top) * image[1] / h - 0.5


