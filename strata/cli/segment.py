"""``strata segment CAPTURE --background x0,y0,x1,y1[@IMAGE] -o MASKDIR``: silhouettes by colour statistics.

The background model (thesis §3.2.1, see :mod:`strata.capture.segment`) is fitted once to the pixels of every
``--background`` rectangle, pooled, and applied to every image of the capture. A rectangle covers the pixels
x0 ≤ x < x1, y0 ≤ y < y1 (x right, y down, like an array slice) of the image named after ``@`` (a file name
or stem in the capture), or of the capture's first image when no image is named: the first image is the one a
user looks at to pick the rectangle, and "every image" would demand that the rectangle be background in
all views. ``--alpha`` instead writes the masks stored in the images' alpha channel.

CAPTURE is any capture layout ``strata`` reads (native, NeRF, COLMAP, Middlebury; auto-detected) or a plain
folder of images. One PNG per image is written into MASKDIR, named by the image's stem, 255 = object, and
MASKDIR appears only when every mask is written.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.formats import detect_layout, load_capture
from strata.capture.segment import (
    DEFAULT_TAU,
    Rect,
    SegmentConfig,
    fit_background_rects,
    mask_from_alpha,
    segment,
)
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, capture_inputs, plan
from strata.core.errors import InputError
from strata.core.images import list_images, read_image, write_png
from strata.core.outputs import atomic_path

_RECT = re.compile(r"^\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*(?:@(.+))?$")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _non_negative(text: str) -> int:
    if not text.isdecimal():
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}")
    return int(text)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "segment", help="silhouette masks from background colour statistics (or from alpha)",
        description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("capture", metavar="CAPTURE", type=Path,
                        help="capture folder (native, NeRF, COLMAP, Middlebury) or a plain folder of images")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--background", metavar="x0,y0,x1,y1[@IMAGE]", action="append",
                        help="a rectangle of plain background (repeatable; default image: the first)")
    source.add_argument("--alpha", action="store_true", help="write the masks held in the images' alpha channel")
    parser.add_argument("--tau", type=_positive, default=DEFAULT_TAU,
                        help=f"threshold in background standard deviations (default {DEFAULT_TAU:g}; dark or "
                             "textured real backgrounds may need 10-15)")
    parser.add_argument("--close", type=_non_negative, default=SegmentConfig.close_radius, metavar="PX",
                        help="closing radius in pixels (default %(default)s)")
    parser.add_argument("--grow", type=int, default=SegmentConfig.grow, metavar="PX",
                        help="grow (>0) or shrink (<0) each mask by this many pixels (default %(default)s)")
    parser.add_argument("--keep", type=_non_negative, default=SegmentConfig.keep_components, metavar="N",
                        help="keep the N largest connected regions, 0 = all (default %(default)s; raise it when "
                             "the frame cuts the object into pieces)")
    parser.add_argument("--fill-holes", type=_non_negative, default=SegmentConfig.fill_holes_area, metavar="AREA",
                        help="fill enclosed background regions smaller than AREA pixels (default %(default)s)")
    parser.add_argument("-o", "--output", metavar="MASKDIR", type=Path, required=True,
                        help="new (or empty) folder of masks to write")
    add_overwrite_option(parser)
    parser.set_defaults(func=run)


def capture_images(path: Path) -> list[Path]:
    """Image paths of a capture in any layout, or of a plain folder of images."""
    try:
        detect_layout(path)
    except InputError:
        if path.is_dir() and list_images(path):
            return list_images(path)
        raise
    return load_capture(path).images


def parse_rect(text: str) -> tuple[Rect, str | None]:
    """``x0,y0,x1,y1[@IMAGE]`` → the rectangle and the image name (None when absent)."""
    match = _RECT.match(text)
    if match is None:
        raise InputError("--background", "rectangle", f"expected x0,y0,x1,y1[@IMAGE] in integers, got {text!r}")
    x0, y0, x1, y1 = (int(v) for v in match.groups()[:4])
    return Rect(x0, y0, x1, y1), match.group(5)


def find_image(images: list[Path], name: str, capture: Path) -> int:
    for i, path in enumerate(images):
        if name in (path.name, path.stem):
            return i
    raise InputError("--background", "IMAGE", f"no image named {name!r} in {capture}")


def run(args: argparse.Namespace) -> int:
    images = capture_images(args.capture)  # only lists them: cheap
    plan(args, [Output(args.output, FOLDER)], [*capture_inputs(args.capture), *images])
    stems = [p.stem for p in images]
    if len(set(stems)) != len(stems):
        dup = next(s for s in stems if stems.count(s) > 1)
        raise InputError(args.capture, "images", f"two images share the stem {dup!r}; masks are named by stem")
    config = SegmentConfig(tau=args.tau, close_radius=args.close, grow=args.grow, keep_components=args.keep,
                           fill_holes_area=args.fill_holes)
    model = None
    if not args.alpha:
        rects = [parse_rect(text) for text in args.background]
        picked = [(0 if name is None else find_image(images, name, args.capture), rect) for rect, name in rects]
        cache = {i: read_image(images[i]) for i in {i for i, _ in picked}}
        model = fit_background_rects([(cache[i], rect) for i, rect in picked], config.noise_floor,
                                     sources=[images[i] for i, _ in picked])
    fractions = []
    with atomic_path(args.output) as tmp:
        tmp.mkdir()
        for path in tqdm(images, desc="segment", unit="image", disable=None):
            pixels = read_image(path)
            mask = mask_from_alpha(pixels, path) if model is None else segment(pixels, model, config)
            if not mask.any():
                hint = "the alpha channel is empty" if model is None else f"τ = {config.tau:g} may be too high"
                raise InputError(path, "mask", f"no pixel was classified as object ({hint})")
            write_png(tmp / f"{path.stem}.png", mask)
            fractions.append(mask.mean())
    source = "alpha" if model is None else f"τ = {config.tau:g}"
    print(f"segmented {len(images)} images ({source}) -> {args.output}: mean object fraction "
          f"{float(np.mean(fractions)):.3f}")
    return 0
