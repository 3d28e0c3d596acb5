"""``strata import SRC -o DST``: convert a capture in any supported layout into a native capture folder.

The source layout (native, NeRF/nerfstudio, COLMAP text, Middlebury) is auto-detected and its cameras are
converted to Strata's OpenCV convention; images are checked by decoding them and copied; masks are written
when the source has them or its images carry alpha. A COLMAP camera with lens distortion is undistorted to a
pinhole through pycolmap (photos into a temporary folder, never beside the input, then into the output like
any other). The output appears only when complete.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from strata.capture.formats import detect_layout, load_capture
from strata.capture.formats.colmap import undistort_colmap
from strata.capture.formats.native import write_native
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, capture_inputs, plan


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import", help="convert a NeRF, COLMAP, Middlebury or native capture into a native capture folder",
        description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("src", metavar="SRC", type=Path,
                        help="capture folder (or a transforms*.json / *_par.txt file); layout auto-detected")
    parser.add_argument("-o", "--output", metavar="DST", type=Path, required=True,
                        help="new (or empty) native capture folder to write")
    add_overwrite_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    dest: Path = args.output
    plan(args, [Output(dest, FOLDER)], capture_inputs(args.src))
    layout = detect_layout(args.src)
    undistorted = 0
    if layout == "colmap":
        # The undistorted photos must outlive the read until write_native has copied them into the output.
        with tempfile.TemporaryDirectory(prefix="strata-import-") as work:
            capture, undistorted = undistort_colmap(args.src, Path(work))
            write_native(capture, dest)
    else:
        capture = load_capture(args.src)
        write_native(capture, dest)
    masks = "yes" if (dest / "masks").is_dir() else "no"
    print(f"imported {layout} capture {args.src} -> {dest}: {len(capture)} views, masks: {masks}")
    if undistorted:
        print(f"undistorted {undistorted} camera{'s' if undistorted > 1 else ''} to PINHOLE through pycolmap")
    return 0
