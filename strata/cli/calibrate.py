"""``strata calibrate IMAGES --pattern chessboard:COLSxROWS[:SQUARE]``: calibrate a camera from a chessboard.

Prints each image's reprojection RMS and the overall RMS; ``-o OUT.json`` writes intrinsics, distortion
and per-image board poses. With ``--turntable`` the pattern is fixed to the object (it turns with it on a
turntable, or the camera moves round a still board) and ``-o`` names a native capture folder: the
undistorted views with every camera in the board's frame, plus ``calibration.json`` with the turntable
axis and the fit of the camera centres' circle. Views that cannot determine the intrinsics (a board lying
flat on a turntable) take them from an earlier result with ``--intrinsics``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.calibrate import (
    Calibration,
    CalibrationConfig,
    TurntableFit,
    calibrate,
    check_turntable,
    read_intrinsics,
    write_calibration,
    write_turntable_capture,
)
from strata.cli.outputs import FILE, FOLDER, Output, add_overwrite_option, plan
from strata.core.errors import InputError

PATTERN_SYNTAX = "expected chessboard:COLSxROWS[:SQUARE] (inner corners, square size), e.g. chessboard:9x6:0.025"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate", help="calibrate a camera from chessboard photos; --turntable writes a native capture",
        description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("images", metavar="IMAGES", type=Path, help="folder of photos of the pattern")
    parser.add_argument("--pattern", required=True, metavar="chessboard:COLSxROWS[:SQUARE]",
                        help="inner corners per row × per column, and the square size (default 1) in the unit "
                             "the cameras should use")
    parser.add_argument("-o", "--output", metavar="OUT", type=Path,
                        help="result JSON to write; with --turntable, the native capture folder to write")
    parser.add_argument("--turntable", action="store_true",
                        help="the pattern turns with the object: write its views as a native capture folder")
    parser.add_argument("--intrinsics", metavar="CALIB.json", type=Path,
                        help="keep K and distortion from an earlier `strata calibrate -o` result, fit poses only")
    add_overwrite_option(parser)
    parser.set_defaults(func=run)


def parse_pattern(text: str) -> CalibrationConfig:
    """``chessboard:9x6`` or ``chessboard:9x6:0.025`` → a config; errors name ``--pattern``."""
    m = re.fullmatch(r"(\w+):(\d+)[xX×](\d+)(?::([^:]+))?", text.strip())
    if m is None:
        raise InputError("--pattern", repr(text), PATTERN_SYNTAX)
    kind, cols, rows, square = m.groups()
    if kind != "chessboard":
        raise InputError("--pattern", repr(text), f"unknown pattern kind {kind!r}; {PATTERN_SYNTAX}")
    try:
        size = float(square) if square is not None else 1.0
    except ValueError:
        raise InputError("--pattern", repr(text), f"square size {square!r} is not a number; {PATTERN_SYNTAX}") \
            from None
    try:
        return CalibrationConfig(int(cols), int(rows), size, kind)
    except InputError as exc:
        raise InputError("--pattern", repr(text), exc.message) from None


def _check_args(args: argparse.Namespace, config: CalibrationConfig) -> None:
    """Everything about the output that can fail before the images are read."""
    dest: Path | None = args.output
    if args.turntable and dest is None:
        raise InputError("--turntable", "-o", "needs -o CAPTURE_DIR, the native capture folder to write")
    if args.turntable:
        check_turntable(config)
    if dest is not None:
        plan(args, [Output(dest, FOLDER if args.turntable else FILE)], [args.images, args.intrinsics])


def _report(calibration: Calibration) -> None:
    width = max(len(v.file) for v in calibration.views)
    print(f"{'image':<{width}}  rms (px)")
    for v in calibration.views:
        print(f"{v.file:<{width}}  {v.rms:8.3f}")
    if calibration.skipped:
        print(f"skipped, no {calibration.config.describe()} found: {', '.join(calibration.skipped)}")
    print(f"overall rms {calibration.rms:.3f} px over {len(calibration.views)} images")
    values = dict(zip(("fx", "fy", "cx", "cy"), calibration.K[[0, 1, 0, 1], [0, 1, 2, 2]], strict=True))
    std = calibration.K_std
    entries = "  ".join(f"{k} {v:.2f}" + (f" ± {std[k]:.2f}" if std else "") for k, v in values.items())
    print(f"K: {entries}" + ("" if std else "  (given)"))
    print("distortion (k1 k2 p1 p2 k3 ...):", np.array2string(calibration.distortion, precision=4))


def _report_turntable(fit: TurntableFit, dest: Path) -> None:
    fmt = lambda a: np.array2string(a, precision=3)  # noqa: E731
    print(f"turntable axis {fmt(fit.axis)} through {fmt(fit.axis_point)} (board frame)")
    print(f"camera centres: circle radius {fit.radius:.4g}, rms distance from its plane {fit.plane_rms:.3g}, "
          f"from the circle {fit.circle_rms:.3g}")
    print(f"wrote native capture {dest}")


def run(args: argparse.Namespace) -> int:
    config = parse_pattern(args.pattern)
    _check_args(args, config)
    intrinsics = read_intrinsics(args.intrinsics) if args.intrinsics is not None else None
    calibration = calibrate(args.images, config, intrinsics,
                            lambda paths: tqdm(paths, desc="finding corners", unit="image", disable=None))
    _report(calibration)
    if args.turntable:
        _report_turntable(write_turntable_capture(calibration, args.output), args.output)
    elif args.output is not None:
        write_calibration(calibration, args.output)
        print(f"wrote {args.output}")
    return 0
