"""Synthetic point tracks with known truth, for checking orthographic structure from motion (thesis §3.1).

N points uniform in a box of ±``half`` px (depth scaled to ±``depth``), seen by M orthographic cameras with
random rotations (uniform on SO(3)), optional per-frame scales s_f (weak perspective) and translations near
the centre of a 500×500 image: x = s_f R_f[:2] X + t_f plus Gaussian noise of σ = ``noise`` px. Optional
gross outliers: a fraction of the points is thrown 20–50 px off in a random direction in about 60 % of the
frames (``outliers``), or each entry on its own with probability ``entry_outliers`` (a tracker jumping for a
frame or two). Optional missing entries: each (frame, point) is lost with probability ``missing``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from strata.capture.tracks import Tracks

SIZE = 500


@dataclass(frozen=True, eq=False)
class SyntheticTracks:
    """The tracks, the true points (N, 3), the true per-frame scales (M,), which points are outliers (N,) and
    which entries were thrown off on their own (M, N)."""

    tracks: Tracks
    points: np.ndarray
    scales: np.ndarray
    outliers: np.ndarray
    bad_entries: np.ndarray


def synthetic_tracks(seed: int = 0, frames: int = 30, points: int = 100, noise: float = 0.5,
                     scales: tuple[float, float] | None = None, outliers: float = 0.0, missing: float = 0.0,
                     half: float = 80.0, depth: float | None = None, entry_outliers: float = 0.0) -> SyntheticTracks:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-half, half, (points, 3))
    pts[:, 2] *= (half if depth is None else depth) / half
    rot = Rotation.random(frames, random_state=seed).as_matrix()
    s = np.ones(frames) if scales is None else rng.uniform(*scales, frames)
    t = SIZE / 2 + rng.uniform(-40, 40, (frames, 2))
    x = s[:, None] * (rot[:, 0] @ pts.T) + t[:, :1] + rng.normal(0, noise, (frames, points))
    y = s[:, None] * (rot[:, 1] @ pts.T) + t[:, 1:] + rng.normal(0, noise, (frames, points))
    bad = np.zeros(points, dtype=bool)
    if outliers:
        bad[rng.choice(points, round(outliers * points), replace=False)] = True
        for p in np.flatnonzero(bad):
            hit = rng.random(frames) < 0.6
            ang, mag = rng.uniform(0, 2 * np.pi, frames), rng.uniform(20, 50, frames)
            x[hit, p] += (mag * np.cos(ang))[hit]
            y[hit, p] += (mag * np.sin(ang))[hit]
    jumped = np.zeros((frames, points), dtype=bool)
    if entry_outliers:
        jumped = rng.random((frames, points)) < entry_outliers
        ang, mag = rng.uniform(0, 2 * np.pi, jumped.sum()), rng.uniform(20, 50, jumped.sum())
        x[jumped] += mag * np.cos(ang)
        y[jumped] += mag * np.sin(ang)
    if missing:
        hole = rng.random((frames, points)) < missing
        x[hole] = np.nan
        y[hole] = np.nan
    return SyntheticTracks(Tracks(x, y, SIZE, SIZE), pts, s, bad, jumped)
