"""Point tracking through a frame sequence for orthographic structure from motion (thesis §3.1, §6.1.1).

Method. Features are proposed in the first frame with the Shi–Tomasi "good features to track" criterion
(Shi & Tomasi 1994): pixels whose 2×2 gradient structure tensor has a large smaller eigenvalue, thinned by a
minimum distance and optionally refined to sub-pixel position. Each point (proposed or user-chosen) is then
followed frame to frame by the pyramidal Lucas–Kanade / KLT tracker (Lucas & Kanade 1981; Tomasi & Kanade
1991): a Gauss–Newton fit of the translation of a small window, coarse to fine over an image pyramid, here
``cv2.calcOpticalFlowPyrLK``. Every step is checked forward–backward (Kalal et al. 2010): the point found in
frame k is tracked back to frame k−1, and the distance between that round trip and the starting position is
the forward–backward error. A point is lost when either direction fails (status 0, a singular structure
tensor), when the error exceeds ``fb_threshold`` pixels, or when it leaves the image; once lost it stays lost
(NaN in all later frames), as Tomasi–Kanade factorization needs tracks without re-identification.

Coordinates follow Strata's convention, which is also OpenCV's: pixel centres at integers, x right, y down.

- B. D. Lucas, T. Kanade. "An Iterative Image Registration Technique with an Application to Stereo Vision."
  IJCAI 1981.
- C. Tomasi, T. Kanade. "Detection and Tracking of Point Features." CMU-CS-91-132, 1991.
- J. Shi, C. Tomasi. "Good Features to Track." CVPR 1994.
- Z. Kalal, K. Mikolajczyk, J. Matas. "Forward-Backward Error: Automatic Detection of Tracking Failures."
  ICPR 2010.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from strata.capture.tracks import Tracks
from strata.core.errors import InputError
from strata.core.images import IMAGE_SUFFIXES, read_image

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv")

Frames = Sequence[np.ndarray] | Callable[[int], np.ndarray]


@dataclass(frozen=True)
class TrackingConfig:
    """Parameters of feature proposal and pyramidal KLT tracking.

    ``window``: side of the square LK window (pixels, odd). ``levels``: pyramid levels above the full image.
    ``max_features``, ``quality``, ``min_distance``, ``block_size``: Shi–Tomasi proposal (``quality`` is the
    fraction of the best corner's response a corner must reach). ``subpixel``: refine proposals with
    ``cv2.cornerSubPix``. ``fb_threshold``: the largest forward–backward error (pixels) a step may have.
    ``max_iterations``, ``epsilon``: LK termination (iterations per level, update size in pixels).
    ``min_eigenvalue``: LK status 0 below this normalised smaller eigenvalue of the window's structure tensor.
    """

    window: int = 21
    levels: int = 3
    max_features: int = 500
    quality: float = 0.01
    min_distance: float = 7.0
    block_size: int = 7
    subpixel: bool = True
    fb_threshold: float = 1.0
    max_iterations: int = 30
    epsilon: float = 0.01
    min_eigenvalue: float = 1e-4

    @property
    def criteria(self) -> tuple[int, int, float]:
        return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.max_iterations, self.epsilon)


@dataclass(frozen=True, eq=False)
class TrackResult:
    """The tracks, and the M×N forward–backward error of each accepted step (NaN in frame 0 and where lost)."""

    tracks: Tracks
    fb_error: np.ndarray

    @property
    def median_fb_error(self) -> float:
        e = self.fb_error[np.isfinite(self.fb_error)]
        return float(np.median(e)) if e.size else float("nan")


def to_grey(frame: np.ndarray, bgr: bool = False) -> np.ndarray:
    """A uint8 H×W, H×W×1, H×W×3 (RGB, or BGR when ``bgr``) or H×W×4 frame as a contiguous uint8 H×W image."""
    frame = np.asarray(frame)
    if frame.dtype != np.uint8:
        raise InputError("frames", "dtype", f"expected uint8 frames, got {frame.dtype}")
    if frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[:, :, 0]
    elif frame.ndim == 3 and frame.shape[2] in (3, 4):
        code = {(3, False): cv2.COLOR_RGB2GRAY, (3, True): cv2.COLOR_BGR2GRAY,
                (4, False): cv2.COLOR_RGBA2GRAY, (4, True): cv2.COLOR_BGRA2GRAY}[frame.shape[2], bgr]
        frame = cv2.cvtColor(frame, code)
    elif frame.ndim != 2:
        raise InputError("frames", "shape", f"expected an H×W or H×W×C frame, got shape {frame.shape}")
    return np.ascontiguousarray(frame)


def _natural_key(name: str) -> list:
    return [(0, int(part), part) if part.isdecimal() else (1, 0, part.lower()) for part in re.split(r"(\d+)", name)]


def frame_files(folder: str | os.PathLike) -> list[Path]:
    """Image files in a folder ordered by the numbers in their names (``seq2`` before ``seq10``)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "frames", "folder not found")
    return sorted((p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
                  key=lambda p: _natural_key(p.name))


class VideoFrames:
    """Frames of a video file by index, decoded sequentially (seeking only when asked out of order), BGR."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(self.path, "video", "file not found")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise InputError(self.path, "video", "cannot be opened as a video")
        self.count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._next = 0

    def __call__(self, index: int) -> np.ndarray:
        if index != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, frame = self._cap.read()
        if not ok:
            raise InputError(self.path, f"frame {index}", "could not be decoded")
        self._next = index + 1
        return frame

    def close(self) -> None:
        self._cap.release()


@dataclass
class FrameSource:
    """A frame sequence opened from disk: ``frame(i)`` (uint8 grey H×W), ``count``, and the frames' files."""

    frame: Callable[[int], np.ndarray]
    count: int
    files: tuple[str, ...]


def open_frames(path: str | os.PathLike, start: int | None = None, stop: int | None = None) -> FrameSource:
    """A folder of images (natural order) or a video file, restricted to ``[start:stop]`` (slice semantics)."""
    path = Path(path)
    if path.is_dir():
        files = frame_files(path)
        if not files:
            raise InputError(path, "frames", f"no image files ({', '.join(IMAGE_SUFFIXES)}) in the folder")
        files = files[slice(start, stop)]
        return FrameSource(lambda i: to_grey(read_image(files[i])), len(files), tuple(str(f) for f in files))
    if not path.exists():
        raise InputError(path, "frames", "no such folder or video file")
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(path, "frames", f"expected a folder of images or a video ({', '.join(VIDEO_SUFFIXES)})")
    video = VideoFrames(path)
    indices = range(video.count)[slice(start, stop)]
    return FrameSource(lambda i: to_grey(video(indices[i]), bgr=True), len(indices), ())


def propose_features(frame: np.ndarray, config: TrackingConfig | None = None,
                     mask: np.ndarray | None = None) -> np.ndarray:
    """Shi–Tomasi corners of a frame as (N,2) float64 (x, y), strongest first, all inside the image;
    ``mask`` (bool H×W) limits where."""
    config = config or TrackingConfig()
    grey = to_grey(frame)
    m = None if mask is None else np.ascontiguousarray(mask, dtype=np.uint8)
    corners = cv2.goodFeaturesToTrack(grey, maxCorners=config.max_features, qualityLevel=config.quality,
                                      minDistance=config.min_distance, mask=m, blockSize=config.block_size)
    if corners is None:
        return np.zeros((0, 2))
    if config.subpixel:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 0.001)
        corners = cv2.cornerSubPix(grey, corners.astype(np.float32), (5, 5), (-1, -1), criteria)
    corners = corners.reshape(-1, 2).astype(np.float64)
    return corners[_inside(corners, grey.shape[1], grey.shape[0])]  # refinement can push edge corners out


def _inside(p: np.ndarray, width: int, height: int) -> np.ndarray:
    return np.isfinite(p).all(axis=1) & (p[:, 0] >= 0) & (p[:, 0] <= width - 1) & (p[:, 1] >= 0) & (
        p[:, 1] <= height - 1)


def track_detailed(frames: Frames, points: np.ndarray | None = None, config: TrackingConfig | None = None,
                   progress: Callable[[int], object] | None = None, count: int | None = None,
                   files: Sequence[str] = ()) -> TrackResult:
    """Track ``points`` ((N,2) in the first frame; proposed by :func:`propose_features` when None) through
    ``frames`` (a sequence of uint8 frames, or a callable ``frame(i)`` with ``count``) and return the tracks
    with the forward–backward error of every step. ``progress(1)`` is called once per frame."""
    config = config or TrackingConfig()
    if callable(frames):
        if count is None:
            raise ValueError("count is required when frames is a callable")
        get = frames
    else:
        count = len(frames) if count is None else count
        get = frames.__getitem__
    if count < 2:
        raise InputError("frames", "count", f"need at least 2 frames to track, got {count}")
    first = to_grey(get(0))
    height, width = first.shape
    if points is None:
        points = propose_features(first, config)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    outside = ~_inside(points, width, height)
    if outside.any():
        k = int(np.argmax(outside))
        raise InputError("points", f"points[{k}]", f"({points[k, 0]:g}, {points[k, 1]:g}) is outside the first "
                         f"{width}×{height} frame")
    n = len(points)
    xs, ys = np.full((count, n), np.nan), np.full((count, n), np.nan)
    fb_error = np.full((count, n), np.nan)
    xs[0], ys[0] = points[:, 0], points[:, 1]
    alive = np.ones(n, dtype=bool)
    current = points.astype(np.float32)
    win = (config.window, config.window)
    lk = dict(winSize=win, criteria=config.criteria, minEigThreshold=config.min_eigenvalue)

    lk["maxLevel"] = config.levels
    prev = first
    if progress is not None:
        progress(1)
    for k in range(1, count):
        grey = to_grey(get(k))
        if grey.shape != (height, width):
            raise InputError("frames", f"frame {k}", f"is {grey.shape[1]}×{grey.shape[0]}, the first frame is "
                             f"{width}×{height}")
        idx = np.flatnonzero(alive)
        if idx.size:
            p0 = current[idx].reshape(-1, 1, 2)
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, grey, p0, None, **lk)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(grey, prev, p1, None, **lk)
            p1, back = p1.reshape(-1, 2), back.reshape(-1, 2)
            err = np.linalg.norm(back.astype(np.float64) - p0.reshape(-1, 2), axis=1)
            ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (err <= config.fb_threshold) & _inside(p1, width, height)
            alive[idx[~ok]] = False
            kept = idx[ok]
            current[kept] = p1[ok]
            xs[k, kept], ys[k, kept] = p1[ok, 0], p1[ok, 1]
            fb_error[k, kept] = err[ok]
        prev = grey
        if progress is not None:
            progress(1)
    return TrackResult(Tracks(xs, ys, width, height, tuple(files)), fb_error)


def track(frames: Frames, points: np.ndarray | None = None, config: TrackingConfig | None = None,
          progress: Callable[[int], object] | None = None, count: int | None = None,
          files: Sequence[str] = ()) -> Tracks:
    """:func:`track_detailed` without the forward–backward errors: M×N tracks, NaN from the frame a point is lost."""
    return track_detailed(frames, points, config, progress, count, files).tracks
