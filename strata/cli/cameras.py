"""``strata cameras PHOTOS -o CAPTURE``: perspective cameras from plain photos (pycolmap: SIFT, matching, mapping).

The photos are ``PHOTOS/`` (or ``PHOTOS/images/``), with masks carried over from ``PHOTOS/masks/`` (same
stems) when there are any. The registered photos are undistorted to pinhole cameras and written as a native
capture (``images/``, ``masks/``, ``cameras.json``), which every other command reads; photos that did not
register are listed and left out. COLMAP's database and models are made in a temporary folder. See
:mod:`strata.capture.colmap_cameras` for the method.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from tqdm import tqdm

from strata.capture.colmap_cameras import (
    CAMERA_MODELS,
    EXHAUSTIVE_MAX,
    MATCHINGS,
    STAGES,
    CamerasConfig,
    estimate_cameras,
)
from strata.capture.formats.native import write_native
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, plan

DEFAULTS = CamerasConfig()


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("cameras", help="perspective cameras from plain photos (pycolmap) → native capture",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("photos", metavar="PHOTOS", type=Path, help="folder of photos (or holding images/, masks/)")
    parser.add_argument("-o", "--output", metavar="CAPTURE", type=Path, required=True,
                        help="new (or empty) native capture folder to write")
    add_overwrite_option(parser)
    parser.add_argument("--matching", choices=MATCHINGS, default=DEFAULTS.matching,
                        help=f"image pairs to match: every pair, or each photo with its next --overlap (auto: "
                             f"exhaustive up to {EXHAUSTIVE_MAX} photos)")
    parser.add_argument("--overlap", type=int, default=DEFAULTS.overlap, metavar="N",
                        help=f"sequential matching: photos matched after each (default {DEFAULTS.overlap})")
    parser.add_argument("--turntable", action="store_true",
                        help="the photos go round the object in name order (a closed ring): match each with its "
                             "--neighbours nearest on either side, around the loop, and adjust the cameras as one "
                             "camera turning about one axis where that fits the features")
    parser.add_argument("--neighbours", type=int, default=DEFAULTS.neighbours, metavar="K",
                        help=f"turntable: ring neighbours matched on each side (default {DEFAULTS.neighbours})")
    parser.add_argument("--no-turntable-adjust", dest="turntable_adjust", action="store_false",
                        help="turntable: keep the free cameras (six numbers a view) instead of one axis")
    parser.add_argument("--shared-intrinsics", action="store_true",
                        help="one camera (focal, distortion) for all photos, as from one fixed lens")
    parser.add_argument("--camera-model", choices=CAMERA_MODELS, default=DEFAULTS.camera_model,
                        help=f"COLMAP camera model while estimating (default {DEFAULTS.camera_model}); the output "
                             "is undistorted to pinholes")
    parser.add_argument("--threshold", type=float, metavar="T",
                        help="features only where grey > T (0..1, dilated), for dark backgrounds")
    parser.add_argument("--peak-threshold", type=float, default=DEFAULTS.peak_threshold, metavar="P",
                        help=f"SIFT peak threshold (default {DEFAULTS.peak_threshold}; lower finds more features)")
    parser.add_argument("--max-features", type=int, default=DEFAULTS.max_features, metavar="N",
                        help=f"SIFT features per photo at most (default {DEFAULTS.max_features})")
    parser.add_argument("--no-merge", dest="merge", action="store_false",
                        help="keep the mapper's largest model instead of merging partial models that share views")
    parser.add_argument("--threads", type=int, default=DEFAULTS.threads, metavar="N",
                        help=f"threads for features, matching and mapping (default {DEFAULTS.threads})")
    parser.add_argument("--seed", type=int, default=DEFAULTS.seed, help="random seed (RANSAC, mapper)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    dest: Path = args.output
    plan(args, [Output(dest, FOLDER)], [args.photos])
    config = CamerasConfig(matching=args.matching, overlap=args.overlap, turntable=args.turntable,
                           neighbours=args.neighbours, shared_intrinsics=args.shared_intrinsics,
                           camera_model=args.camera_model, threshold=args.threshold,
                           peak_threshold=args.peak_threshold, max_features=args.max_features, merge=args.merge,
                           turntable_adjust=args.turntable_adjust, threads=args.threads, seed=args.seed).validated()
    with tempfile.TemporaryDirectory(prefix="strata-cameras-") as tmp, \
            tqdm(total=len(STAGES), desc="cameras", unit="stage", leave=False, disable=None) as bar:
        def stage(name: str) -> None:
            bar.set_postfix_str(name)
            bar.update(STAGES.index(name) - bar.n)

        result = estimate_cameras(args.photos, Path(tmp), config, stage)
        bar.update(len(STAGES) - bar.n)
        write_native(result.capture, dest)
    registered = len(result.capture)
    models = " + ".join(map(str, result.models))
    print(f"cameras {args.photos} -> {dest}: {registered}/{result.total} views registered "
          f"(mapper models: {models} views{', merged' if len(result.models) > 1 and config.merge else ''}; "
          f"{result.pairs} matched pairs), mean reprojection error {result.reprojection_error:.3f} px, "
          f"focal {result.focal:.1f} px, masks: {'yes' if result.capture.masks is not None else 'no'}")
    if result.free_error is not None:
        kept = "cameras adjusted on one axis" if result.turntable else \
            "free cameras kept (one axis does not fit their features)"
        print(f"turntable: {kept}; the free cameras' error was {result.free_error:.3f} px")
    if result.unregistered:
        shown = ", ".join(result.unregistered[:5]) + (", …" if len(result.unregistered) > 5 else "")
        print(f"not registered (left out): {shown}")
    return 0
