"""Point tracks through a sequence of frames, and the track file (thesis §3.1, §6.1.1).

A track file is JSON ``{"frames": M, "points": N, "x": [[…N…] × M], "y": [[…N…] × M]}``, pixel coordinates in
Strata's convention (pixel centres at integers, x right, y down), ``null`` where a point is lost in a frame.
Optional ``"width"``/``"height"`` (the frames' size, so out-of-image positions are caught) and ``"files"``
(the frame images, in order).

:class:`Tracks` holds them as M×N float arrays with NaN for missing. :func:`hotel_tracks` reads the CMU hotel
track file (MATLAB ``Xs``, ``Ys``, 1-based) into the same form.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strata.core import fields
from strata.core.errors import InputError
from strata.core.jsonio import read_json
from strata.core.outputs import atomic_path

MIN_FRAMES, MIN_POINTS = 3, 4


@dataclass(frozen=True, eq=False)
class Tracks:
    """``x``, ``y``: M frames × N points float64, NaN where a point is lost; the frames' size and files."""

    x: np.ndarray
    y: np.ndarray
    width: int | None = None
    height: int | None = None
    files: tuple[str, ...] = ()

    @property
    def frames(self) -> int:
        return self.x.shape[0]

    @property
    def points(self) -> int:
        return self.x.shape[1]

    @property
    def visible(self) -> np.ndarray:
        """M×N bool: the point is tracked in the frame."""
        return np.isfinite(self.x) & np.isfinite(self.y)

    def measurement_matrix(self) -> np.ndarray:
        """The 2M×N matrix W of Tomasi–Kanade: rows x_1 … x_M, then y_1 … y_M (NaN where missing)."""
        return np.vstack([self.x, self.y])

    def validated(self, source: object = "tracks") -> Tracks:
        """The tracks, or :class:`InputError` naming the field: too few frames or points, non-finite or
        out-of-image positions, a point never seen."""
        if self.x.shape != self.y.shape or self.x.ndim != 2:
            raise InputError(source, "x/y", f"x is {self.x.shape}, y is {self.y.shape}: expected two M×N arrays")
        if self.frames < MIN_FRAMES:
            raise InputError(source, "frames", f"need at least {MIN_FRAMES} frames, got {self.frames}")
        if self.points < MIN_POINTS:
            raise InputError(source, "points", f"need at least {MIN_POINTS} points, got {self.points}")
        for name, a in (("x", self.x), ("y", self.y)):
            bad = np.isinf(a)
            if bad.any():
                f, p = np.argwhere(bad)[0]
                raise InputError(source, f"{name}[{f}][{p}]", "is infinite (use null for a lost point)")
        if (np.isnan(self.x) != np.isnan(self.y)).any():
            f, p = np.argwhere(np.isnan(self.x) != np.isnan(self.y))[0]
            raise InputError(source, f"x/y[{f}][{p}]", "one coordinate is null and the other is not")
        if self.width is not None and self.height is not None:
            vis = self.visible
            out = vis & ((self.x < -0.5) | (self.x > self.width - 0.5) | (self.y < -0.5) | (self.y > self.height - 0.5))
            if out.any():
                f, p = np.argwhere(out)[0]
                raise InputError(source, f"x/y[{f}][{p}]", f"({self.x[f, p]:.1f}, {self.y[f, p]:.1f}) is outside the "
                                 f"{self.width}×{self.height} frame")
        seen = self.visible.sum(axis=0)
        if (seen < 2).any():
            raise InputError(source, f"points[{int(np.argmax(seen < 2))}]", "is tracked in fewer than 2 frames")
        return self

    def subset(self, points: np.ndarray) -> Tracks:
        return Tracks(self.x[:, points], self.y[:, points], self.width, self.height, self.files)


def read_tracks(path: str | os.PathLike) -> Tracks:
    """Read and validate a track file."""
    path = Path(path)
    doc = fields.json_object(read_json(path), path, "tracks")
    x, y = (fields.numbers(doc.get(key, fields.MISSING), path, key, (None, None), nullable=True) for key in ("x", "y"))
    for key, size in (("frames", 0), ("points", 1)):
        if key in doc and fields.integer(doc[key], path, key, minimum=0) != x.shape[size]:
            raise InputError(path, key, f"says {doc[key]} but x has shape {x.shape}")
    width, height = (fields.integer(doc[key], path, key, minimum=1) if key in doc else None
                     for key in ("width", "height"))
    files = tuple(fields.string(f, path, f"files[{i}]") for i, f in enumerate(fields.json_list(doc.get("files", []),
                                                                                                path, "files")))
    if files and len(files) != len(x):
        raise InputError(path, "files", f"names {len(files)} frame images for {len(x)} frames")
    tracks = Tracks(x, y, width, height, files)
    return tracks.validated(path)


def write_tracks(path: str | os.PathLike, tracks: Tracks) -> Path:
    """Write a track file atomically (``null`` for lost points)."""
    path = Path(path)

    def rows(a: np.ndarray) -> list:
        return [[None if not np.isfinite(v) else round(float(v), 3) for v in row] for row in a]

    doc = {"frames": tracks.frames, "points": tracks.points, "x": rows(tracks.x), "y": rows(tracks.y)}
    if tracks.width is not None:
        doc["width"], doc["height"] = int(tracks.width), int(tracks.height)
    if tracks.files:
        doc["files"] = list(tracks.files)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc))
    return path


def hotel_tracks(path: str | os.PathLike, width: int = 512, height: int = 480) -> Tracks:
    """The CMU hotel KLT tracks (MATLAB ``Xs``, ``Ys``, frames × points, 1-based pixels) as :class:`Tracks`."""
    from scipy.io import loadmat

    path = Path(path)
    try:
        mat = loadmat(path)
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    except (ValueError, OSError) as exc:
        raise InputError(path, "MATLAB file", f"unreadable ({exc})") from None
    if "Xs" not in mat or "Ys" not in mat:
        raise InputError(path, "Xs/Ys", "the file holds no Xs and Ys track matrices")
    return Tracks(mat["Xs"].astype(np.float64) - 1.0, mat["Ys"].astype(np.float64) - 1.0, width, height).validated(path)
