"""``strata sfm TRACKS -o SFM.json``: shape and motion from point tracks by factorization (thesis §3.1).

TRACKS is a track file (JSON, see :mod:`strata.capture.tracks`) or the CMU hotel MATLAB track file (``.mat``
with ``Xs``, ``Ys``). ``--camera-model auto`` (the default) fits orthography and weak perspective (a per-frame
scale) and keeps the one the information criterion prefers; ``orthographic`` or ``weak-perspective`` forces one
(``--weak-perspective`` is short for the latter; the issue's ``--model`` already names the textured model's
output here). Robust (Cauchy IRLS; outlier entries set aside, tracks more than half spoilt dropped) unless
``--no-robust``. Prints the model and why, frames, points, inliers, flagged entries, residual RMS in pixels and
the orthonormality error of the metric upgrade, and writes SFM.json (points, per-frame R, t and scale,
residual, inliers, flagged entries, model). With ``--frames DIR --model MODEL.glb`` it also builds the textured
model from the frames.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.factorization import CHOICES, factorize, write_sfm
from strata.capture.tracks import Tracks, hotel_tracks, read_tracks
from strata.cli.outputs import FILE, Output, add_overwrite_option, plan
from strata.core.errors import InputError
from strata.core.images import read_image


class _NonFinite(Exception):
    pass


def _reject_constant(name: str) -> float:
    raise _NonFinite(name)


def load_tracks(path: Path) -> Tracks:
    """A validated track file (JSON, with ``NaN``/``Infinity`` literals refused) or a hotel ``.mat`` file."""
    if path.suffix.lower() == ".mat":
        return hotel_tracks(path)
    try:
        json.loads(path.read_text(), parse_constant=_reject_constant)
    except _NonFinite as exc:
        raise InputError(path, "x/y", f"holds {exc.args[0]}, which is not a position (use null for a lost point)") \
            from None
    except (OSError, ValueError, RecursionError):
        pass  # read_tracks reports a missing file or bad JSON
    return read_tracks(path)


def frame_reader(folder: Path, tracks: Tracks) -> Callable[[int], np.ndarray]:
    """``frame(f)``: the image of track frame f from ``folder`` (the tracks' file names when they are all there,
    else the folder's images in natural order, the first M of them), as uint8 grey H×W or RGB H×W×3."""
    from strata.capture.tracking import frame_files

    named = [folder / Path(name).name for name in tracks.files]
    if len(named) == tracks.frames and all(p.is_file() for p in named):
        paths = named
    else:
        paths = frame_files(folder)[:tracks.frames]
        if len(paths) < tracks.frames:
            raise InputError(folder, "--frames", f"holds {len(paths)} images for {tracks.frames} tracked frames")

    def frame(f: int) -> np.ndarray:
        pixels = read_image(paths[f])
        return pixels[..., 0] if pixels.shape[2] == 1 else pixels[..., :3]

    return frame


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sfm", help="shape and motion from point tracks (Tomasi–Kanade factorization)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("tracks", metavar="TRACKS", type=Path, help="track file (.json) or hotel tracks (.mat)")
    parser.add_argument("-o", "--output", metavar="SFM.json", type=Path, required=True, help="result to write")
    add_overwrite_option(parser)
    models = parser.add_mutually_exclusive_group()
    models.add_argument("--camera-model", choices=CHOICES, default="auto",
                        help="auto (default): the better of the two by BIC; or force orthographic (Tomasi–Kanade) "
                             "or weak-perspective (a per-frame scale, Poelman–Kanade)")
    models.add_argument("--weak-perspective", dest="camera_model", action="store_const", const="weak-perspective",
                        help="short for --camera-model weak-perspective")
    parser.add_argument("--no-robust", dest="robust", action="store_false",
                        help="plain least squares: no outlier weighting or flagging")
    parser.add_argument("--frames", metavar="FRAMES", type=Path, default=None,
                        help="folder of the frame images (with --model)")
    parser.add_argument("--model", metavar="MODEL.glb", type=Path, default=None,
                        help="also write a textured model built from FRAMES")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if (args.frames is None) != (args.model is None):
        raise InputError("--frames/--model", "options", "give both --frames and --model, or neither")
    if args.frames is not None and not args.frames.is_dir():
        raise InputError(args.frames, "--frames", "not a folder")
    plan(args, [Output(args.output, FILE), *([Output(args.model, FILE, "--model")] if args.model else [])],
         [args.tracks, args.frames])
    tracks = load_tracks(args.tracks)
    with tqdm(desc=f"factorization ({args.camera_model})", unit="sweep", leave=False, disable=None) as bar:
        result = factorize(tracks, model=args.camera_model, robust=args.robust, source=args.tracks,
                           on_sweep=lambda: bar.update())
    model = result.model + (" (chosen by BIC over the other model)" if args.camera_model == "auto" else "")
    if args.model is not None:
        from strata.exchange.model_file import write_model_glb
        from strata.model.sfm_model import build_sfm_model, sfm_orientation

        write_model_glb(args.model, build_sfm_model(tracks, result, frame_reader(args.frames, tracks)),
                        sfm_orientation(result, tracks.width, tracks.height))  # stands up in glTF viewers
    write_sfm(args.output, result)
    print(f"sfm {args.output}: {model}, {tracks.frames} frames, {tracks.points} points, "
          f"{int(result.inliers.sum())} inliers, {result.outlier_entries} outlier entries set aside, "
          f"residual RMS {result.residual_rms:.3f} px, "
          f"orthonormality error {result.orthonormality_error:.2g}"
          + ("" if args.model is None else f", model {args.model}"))
    return 0
