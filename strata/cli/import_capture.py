"""``strata import SRC -o DST``: convert a capture in any supported layout into a native capture folder.

The source layout (native, NeRF/nerfstudio, COLMAP text, Middlebury) is auto-detected and its cameras are
converted to Strata's OpenCV convention; images are checked by decoding them and copied; masks are written
when the source has them or its images carry alpha. The output appears only when complete.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from strata.capture.formats import detect_layout, load_capture
from strata.capture.formats.native import is_native, write_native
from strata.core.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import", help="convert a NeRF, COLMAP, Middlebury or native capture into a native capture folder",
        description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("src", metavar="SRC", type=Path,
                        help="capture folder (or a transforms*.json / *_par.txt file); layout auto-detected")
    parser.add_argument("-o", "--output", metavar="DST", type=Path, required=True,
                        help="native capture folder to write (must not exist, unless --force)")
    parser.add_argument("--force", action="store_true",
                        help="replace DST if it is an existing native capture folder or empty")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    dest: Path = args.output
    if dest.exists():
        replaceable = dest.is_dir() and (is_native(dest) or not any(dest.iterdir()))
        if not args.force:
            raise InputError(dest, "-o", "already exists (pass --force to replace a native capture folder)")
        if not replaceable:
            raise InputError(dest, "-o", "exists and is not a native capture folder; refusing to replace it")
    layout = detect_layout(args.src)
    capture = load_capture(args.src)
    write_native(capture, dest)
    masks = "yes" if (dest / "masks").is_dir() else "no"
    print(f"imported {layout} capture {args.src} -> {dest}: {len(capture)} views, masks: {masks}")
    return 0
