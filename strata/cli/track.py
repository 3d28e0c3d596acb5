"""``strata track FRAMES -o TRACKS.json``: follow points through a frame sequence with pyramidal KLT (thesis §3.1).

FRAMES is a folder of images (ordered by the numbers in their names) or a video file. Points are the user's
(``--points POINTS.json``, a list of [x, y] pairs in the first frame) or Shi–Tomasi good features. Each
frame-to-frame step is checked forward–backward; a point that fails is lost for the rest of the sequence.
Points lost at the very first step (seen in one frame only) are left out of the track file. Prints one
summary line: frames, points, how many survive to the last frame, the median forward–backward error.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.tracking import TrackingConfig, open_frames, track_detailed
from strata.capture.tracks import MIN_FRAMES, MIN_POINTS, write_tracks
from strata.cli.outputs import FILE, Output, add_overwrite_option, plan
from strata.core import fields
from strata.core.errors import InputError
from strata.core.jsonio import read_json


def parse_range(text: str) -> tuple[int | None, int | None]:
    """``START:STOP`` (either may be empty; slice semantics, 0-based, STOP exclusive)."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start, stop = (int(p) if p.strip() else None for p in parts)
    except ValueError:
        raise InputError("--frames", "range", f"expected START:STOP (integers, either may be empty), got {text!r}") \
            from None
    return start, stop


def read_points(path: Path) -> np.ndarray:
    """A JSON list of [x, y] pairs as (N,2) float64."""
    points = fields.numbers(read_json(path), path, "points", (None, 2))
    if len(points) < MIN_POINTS:
        raise InputError(path, "points", f"need at least {MIN_POINTS} points (a track file's minimum), got "
                         f"{len(points)}")
    return points


def register(subparsers: argparse._SubParsersAction) -> None:
    defaults = TrackingConfig()
    parser = subparsers.add_parser("track", help="track points through frames (pyramidal KLT, forward–backward)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("frames", metavar="FRAMES", type=Path, help="folder of frame images, or a video file")
    parser.add_argument("-o", "--output", metavar="TRACKS", type=Path, required=True, help="track file to write (JSON)")
    add_overwrite_option(parser)
    parser.add_argument("--points", metavar="POINTS", type=Path, default=None,
                        help="JSON list of [x, y] pairs in the first frame (default: propose good features)")
    parser.add_argument("--frames", dest="range", metavar="START:STOP", type=str, default=None,
                        help="frames to use, 0-based, STOP exclusive (default: all)")
    parser.add_argument("--max-points", type=int, default=defaults.max_features, metavar="N",
                        help="most features to propose")
    parser.add_argument("--fb-threshold", type=float, default=defaults.fb_threshold, metavar="PX",
                        help="largest forward–backward error a step may have")
    parser.add_argument("--window", type=int, default=defaults.window, metavar="PX", help="LK window side")
    parser.add_argument("--levels", type=int, default=defaults.levels, help="pyramid levels above the image")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.max_points < MIN_POINTS:
        raise InputError("--max-points", "N", f"must be at least {MIN_POINTS}")
    if not (np.isfinite(args.fb_threshold) and args.fb_threshold > 0):
        raise InputError("--fb-threshold", "PX", "must be a positive number")
    if args.window < 3 or args.window % 2 == 0:
        raise InputError("--window", "PX", "must be an odd number of at least 3")
    if not 0 <= args.levels <= 8:
        raise InputError("--levels", "levels", "must be between 0 and 8")
    plan(args, [Output(args.output, FILE)], [args.frames, args.points])
    start, stop = parse_range(args.range) if args.range is not None else (None, None)
    points = read_points(args.points) if args.points is not None else None
    source = open_frames(args.frames, start, stop)
    if source.count < MIN_FRAMES:
        raise InputError(args.frames, "frames", f"need at least {MIN_FRAMES} frames, got {source.count}"
                         + ("" if args.range is None else f" in --frames {args.range}"))
    config = TrackingConfig(window=args.window, levels=args.levels, max_features=args.max_points,
                            fb_threshold=args.fb_threshold)
    begin = time.perf_counter()
    with tqdm(total=source.count, desc="tracking", unit="frame", leave=False, disable=None) as bar:
        try:
            result = track_detailed(source.frame, points, config, bar.update, source.count, source.files)
        except InputError as exc:
            if exc.source == "points" and args.points is not None:
                raise InputError(args.points, exc.field, exc.message) from None
            raise
    tracks = result.tracks
    seen = tracks.visible.sum(axis=0) >= 2
    if seen.sum() < MIN_POINTS:
        raise InputError(args.frames, "points", f"only {int(seen.sum())} of {tracks.points} points were tracked "
                         f"beyond the first frame; need at least {MIN_POINTS}")
    dropped = np.flatnonzero(~seen)
    tracks = tracks.subset(np.flatnonzero(seen))
    write_tracks(args.output, tracks)
    survive = int(tracks.visible[-1].sum())
    note = ""
    if dropped.size:
        note = f", {dropped.size} lost at the first step left out"
        if args.points is not None:
            note += f" (points {', '.join(str(int(k)) for k in dropped[:10])}{', …' if dropped.size > 10 else ''})"
    print(f"track {args.output}: {tracks.frames} frames, {tracks.points} points{note}, {survive} survive to the "
          f"last frame, median forward–backward error {result.median_fb_error:.4f} px, "
          f"{time.perf_counter() - begin:.2f} s")
    return 0
