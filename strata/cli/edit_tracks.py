"""``strata edit-tracks TRACKS --frames FRAMES``: inspect point tracks and edit them and their triangulation.

The thesis's structure-from-motion system had this GUI (§6.1.1, Fig 6.2). TRACKS is a track file
(:mod:`strata.capture.tracks`) or the CMU hotel ``.mat`` (``Xs``/``Ys``). FRAMES is a folder of the frame
images, taken in the order of the numbers in their names (``seq2`` before ``seq10``), one per tracked frame
(a longer sequence's first images, as for the hotel tracks, which cover frames 0–50 of 101). The
triangulation starts as the Delaunay triangulation of the points' mean positions, or ``--faces`` loads one.
S in the window saves the edited tracks to ``-o`` (default ``TRACKS.edited.json`` beside TRACKS) and the
faces to the same name with ``.faces.json``. The window needs a display (run under Xvfb on a headless
machine); ``--frames-to-draw N --screenshot PNG`` draws N frames, saves the window and closes. Keys and mouse
are listed in :mod:`strata.apps.track_editor`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from strata.apps.track_editor.state import TrackEditorState, frame_number
from strata.apps.track_editor.window import run_track_editor
from strata.capture.tracks import Tracks, hotel_tracks, read_tracks
from strata.cli.outputs import FILE, Output, add_overwrite_option, plan
from strata.cli.render import parse_size
from strata.core.errors import InputError
from strata.core.images import list_images
from strata.model.triangulation import delaunay, read_faces


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("edit-tracks", help="window to inspect and edit point tracks and their "
                                   "triangulation", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("tracks", metavar="TRACKS", type=Path, help="a track .json, or the CMU hotel .mat")
    parser.add_argument("--frames", type=Path, required=True, metavar="FRAMES",
                        help="folder of the frame images (ordered by the numbers in their names)")
    parser.add_argument("-o", "--output", type=Path, metavar="EDITED.json",
                        help="where S saves the edited tracks (default TRACKS.edited.json)")
    add_overwrite_option(parser)
    parser.add_argument("--faces", type=Path, metavar="FACES.json", help="start from this triangulation "
                        "(default: Delaunay of the mean positions)")
    parser.add_argument("--mean", action="store_true", help="draw the triangulation at the points' mean "
                        "positions, not the current frame's (M toggles)")
    parser.add_argument("--rerun", action="store_true", help="run the factorization before the window opens and "
                        "colour the points by their residual (as R then C)")
    parser.add_argument("--start", type=int, default=0, metavar="K", help="first frame shown (0-based)")
    parser.add_argument("--size", type=parse_size, metavar="WxH", help="window size (default the frames' size)")
    parser.add_argument("--frames-to-draw", type=int, metavar="N", help="draw N frames, save the screenshot and "
                        "close")
    parser.add_argument("--screenshot", type=Path, default=Path("strata_edit_tracks.png"), metavar="PNG",
                        help="where P (or --frames-to-draw) saves the window (default strata_edit_tracks.png)")
    parser.set_defaults(func=run)


def load_tracks(path: Path) -> Tracks:
    if path.suffix.lower() == ".mat":
        return hotel_tracks(path)
    return read_tracks(path)


def frame_files(folder: Path, count: int) -> list[Path]:
    if not folder.is_dir():
        raise InputError(folder, "--frames", "not a folder of frame images")
    files = sorted(list_images(folder), key=frame_number)
    if len(files) < count:
        raise InputError(folder, "--frames", f"holds {len(files)} images but the tracks have {count} frames")
    if len(files) > count:
        print(f"using the first {count} of the {len(files)} images in {folder} ({files[0].name} … "
              f"{files[count - 1].name}), one per tracked frame")
    return files[:count]


def run(args: argparse.Namespace) -> int:
    output = args.output or args.tracks.with_name(args.tracks.stem + ".edited.json")
    faces_out = output.with_name(output.stem + ".faces.json")
    plan(args, [Output(output, FILE), Output(faces_out, FILE), Output(args.screenshot, FILE, "--screenshot", True)],
         [args.tracks, args.frames, args.faces])
    tracks = load_tracks(args.tracks)
    frames = frame_files(args.frames, tracks.frames)
    if not 0 <= args.start < tracks.frames:
        raise InputError("--start", "frame", f"expected 0..{tracks.frames - 1}, got {args.start}")
    if args.frames_to_draw is not None and args.frames_to_draw < 1:
        raise InputError("--frames-to-draw", "N", f"expected at least 1, got {args.frames_to_draw}")
    faces = read_faces(args.faces, tracks.points) if args.faces is not None else delaunay(tracks)
    state = TrackEditorState(tracks, faces, frame=args.start, on_current_frame=not args.mean)
    state.frame_names = tuple(f.name for f in frames)
    state.message = f"faces from {args.faces}" if args.faces else "Delaunay of the mean positions"
    if args.rerun:
        if state.rerun():
            state.toggle_residual_colours()
        print(state.message)
    saved = run_track_editor(state, frames, output, faces_out, args.size, args.frames_to_draw, args.screenshot)
    if saved is not None:
        print(state.status())
        print(f"screenshot -> {saved}")
    return 0
