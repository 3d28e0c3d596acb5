"""``strata view MODEL``: an interactive window on a model or scene to orbit, zoom, light and compare.
Left-drag orbits, the wheel zooms, right-drag moves the light, T / G switch technique / granularity, S saves
a screenshot. It needs a display; on a headless machine run it under Xvfb (``xvfb-run -a strata view …``).
``--frames N`` draws N frames, saves ``--screenshot`` and closes. ``strata view CAPTURE --hull`` draws a capture's
visual hull live from its masks instead (:mod:`strata.apps.viewer.hull`: ← / → pick a view, Space turns its mask
off and on).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from strata.apps.viewer import run_viewer
from strata.cli.outputs import FILE, Output, capture_inputs, plan
from strata.cli.render import add_technique_options, check_frame_size, parse_size, parse_vector
from strata.core.errors import InputError
from strata.exchange.scene_file import load_scene, scene_files


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("view", help="interactive window: orbit, zoom, drag the light, switch technique",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("model", metavar="MODEL", type=Path, help="a .glb model or a .json scene (a capture with "
                        "--hull)")
    parser.add_argument("--hull", action="store_true",
                        help="MODEL is a capture with masks: draw its visual hull live on the GPU from the masks")
    add_technique_options(parser)
    parser.add_argument("--light", type=parse_vector, metavar="x,y,z", help="initial light (world direction)")
    parser.add_argument("--size", type=parse_size, default=(960, 720), metavar="WxH", help="window size")
    parser.add_argument("--frames", type=int, metavar="N", help="draw N frames, save the screenshot and close")
    parser.add_argument("--screenshot", type=Path, default=Path("strata_view.png"), metavar="PNG",
                        help="where S (or --frames) saves the window (default strata_view.png)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    inputs = capture_inputs(args.model) if args.hull else scene_files(args.model)
    plan(args, [Output(args.screenshot, FILE, "--screenshot", replaceable=True)], inputs)
    check_frame_size(args.size, "--size")
    if args.hull:
        saved = _view_hull(args)
    else:
        scene = load_scene(args.model, args.light)
        saved = run_viewer(scene, args.size, args.technique, args.granularity, args.frames, args.screenshot)
    if saved is not None:
        print(f"screenshot -> {saved}")
    return 0


def _view_hull(args: argparse.Namespace):
    from strata.apps.viewer.hull import run_hull_viewer
    from strata.capture.bbox import silhouette_bbox
    from strata.capture.formats import load_capture
    from strata.model.orientation import capture_up

    capture = load_capture(args.model)
    if not capture.has_silhouettes:
        raise InputError(capture.source or args.model, "masks", "--hull needs the capture's silhouettes (masks/ or "
                         "images with alpha)")
    masks = capture.all_masks()
    box = silhouette_bbox(capture.cameras, masks, source=str(capture.source or args.model))
    up, _, _ = capture_up(capture.cameras, (box[0] + box[1]) / 2)
    return run_hull_viewer(capture.cameras, masks, box, (0.0, 1.0, 0.0) if up is None else up, args.size, args.frames,
                           args.screenshot)
