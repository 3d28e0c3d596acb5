"""``strata relief build CAPTURE -o MODEL.glb``: a three-tier relief from a fixed camera under known lights (§6.2).

CAPTURE is a lit capture as ``strata relight build`` takes it (native with ``lights.json``, UW photometric
stereo, an RTI folder with its ``.lp``; ``--lights`` or ``--sphere`` as there). Photometric stereo gives the
surface's normals (``--normals``: the robust L1 fit by default, or ``l2``, ``trimmed``, ``cauchy``, ``tukey``),
integrated to a height (``--integration``), which becomes the displacement over the image plane, each texel
raised along the ray of its pixel (so the capture's camera sees the photos' pixels where they were); the photos
become its relightable dynamic texture, re-fitted to the ``software-tetra`` caster's texture look-ups at the
capture's view (:mod:`strata.model.relief`). One ``.glb`` holds all three
tiers, placed in the capture's world with the capture's camera (``strata render MODEL --cameras
CAPTURE/cameras.json`` draws it from there, with ``--technique tetra`` or ``software-tetra``).
``--normal-png FILE.png`` also writes the normals as a 16-bit PNG (RGB = (n + 1)/2 · 65535, surface frame: x
right, y up, z toward the camera; black where no normal was found), as RTI tools read them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from strata.capture.lit_capture import fixed_camera, lit_capture
from strata.cli.outputs import FILE, Output, add_overwrite_option, capture_inputs, plan
from strata.cli.relight import parse_basis, parse_sphere
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.outputs import atomic_path
from strata.eval.relight import to_surface_frame
from strata.exchange.model_file import write_displaced_glb
from strata.model.image_plane import image_plane
from strata.model.normal_integration import METHODS as INTEGRATIONS
from strata.model.orientation import capture_orientation
from strata.model.photometric_stereo import ROBUST_METHODS, write_normal_png
from strata.model.relief import build_relief
from strata.model.relightable import DEFAULT_BUDGET
from strata.render.displacement_raycast import SoftwareTetra


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("relief", help="three-tier reliefs from a fixed camera under known lights",
                                   description="Reliefs: mesh + displacement + light-dependent texture from photos "
                                               "under known lights.")
    actions = parser.add_subparsers(dest="action", required=True)
    build = actions.add_parser("build", help="photos under known lights → a three-tier relief .glb",
                               description=__doc__.splitlines()[0].replace("``", ""))
    build.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with lights")
    build.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    add_overwrite_option(build)
    build.add_argument("--normals", choices=("l2", *ROBUST_METHODS), default="l1",
                       help="photometric stereo: l1 (default, robust to shadows and highlights) or plain l2 …")
    build.add_argument("--integration", choices=INTEGRATIONS, default="auto",
                       help="normals → height: Frankot–Chellappa over the whole image, or a Poisson solve in the mask")
    build.add_argument("--basis", type=parse_basis, default="auto", metavar="auto|Y,U,V",
                       help="the appearance's basis, or auto (default) within --budget")
    build.add_argument("--budget", type=float, default=DEFAULT_BUDGET, metavar="B",
                       help=f"bytes per pixel of the appearance with --basis auto (default {DEFAULT_BUDGET:g})")
    build.add_argument("--normal-png", type=Path, default=None, metavar="FILE.png",
                       help="also write the normals as a 16-bit PNG")
    source = build.add_mutually_exclusive_group()
    source.add_argument("--sphere", type=parse_sphere, default=None, metavar="KIND:cx,cy,r",
                        help="estimate the lights from a chrome or matte sphere in view")
    source.add_argument("--lights", type=Path, default=None, metavar="FILE.lp|lights.json",
                        help="take the light directions from this file instead of the capture's own")
    build.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    if args.normal_png is not None and args.normal_png.suffix.lower() != ".png":
        raise InputError(args.normal_png, "--normal-png", "the normal map must end in .png")
    if not (args.budget > 0 and np.isfinite(args.budget)):
        raise InputError("--budget", "budget", f"expected a positive number of bytes per pixel, got {args.budget}")
    outputs = [Output(args.output, FILE)] + ([Output(args.normal_png, FILE, "--normal-png")] if args.normal_png else [])
    plan(args, outputs, [*capture_inputs(args.capture), args.lights])
    capture, photos, lights = lit_capture(args.capture, args.sphere, args.lights)
    if args.basis != "auto" and max(args.basis) >= len(photos):
        raise InputError("--basis", "basis", f"at most {len(photos) - 1} basis images from {len(photos)} images")
    if len(photos) < 3:
        raise InputError(capture.source or args.capture, "images", f"{len(photos)} photos: photometric stereo needs "
                         "at least 3 lights")
    plane = image_plane(fixed_camera(capture))
    mask = capture.mask(0) if capture.masks is not None else None
    if mask is not None and not mask.any():
        raise InputError(capture.masks[0], "mask", "empty: no pixel of the object")
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    relief = build_relief(linear, to_surface_frame(lights), plane, mask, args.normals, args.integration,
                          None if args.basis == "auto" else args.basis, args.budget, SoftwareTetra())
    write_displaced_glb(args.output, relief.displacement, relief.appearance,
                        capture_orientation([plane.camera], plane.translation), plane)
    if args.normal_png is not None:
        with atomic_path(args.normal_png) as tmp:
            write_normal_png(tmp, relief.normals.normals, relief.normals.valid)
    valid = relief.normals.valid
    texels = relief.height_texels[valid]
    print(f"relief {args.output}: {len(photos)} photos, normals by {args.normals} on {int(valid.sum())} of "
          f"{valid.size} pixels, height {texels.min():.2f} … {texels.max():.2f} texels "
          f"({args.output.stat().st_size} bytes)")
    print(f"  appearance: {relief.report.summary()}")
    if args.normal_png is not None:
        print(f"  normals (16-bit PNG) -> {args.normal_png}")
    return 0
