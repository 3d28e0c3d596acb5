"""``strata scan build SCAN.ply CAPTURE -o MODEL.glb``: a three-tier model from a scan and photos under known lights
(thesis §6.2).

SCAN is a high-resolution triangle mesh (PLY, OBJ, STL, …); CAPTURE a lit capture (a native folder with
``cameras.json`` and ``lights.json``, or another layout the readers detect) whose cameras are in the scan's
frame. The scan is decimated to ``--faces`` triangles (the base), its displacement and normal maps are baked
onto the base's ``--texture``-sided atlas, and the photos, warped into that atlas through the displaced surface
and merged per light, become its light-dependent dynamic texture (within ``--budget`` bytes per texel). One
``.glb`` holds all three tiers (:mod:`strata.model.scan_model`); ``strata render MODEL.glb --cameras
CAPTURE/cameras.json --light=x,y,z --technique software-tetra`` draws it (the light in the scan's frame).
Without masks in the capture the scan's own silhouettes are used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.lit_capture import lit_capture
from strata.cli.displace import read_mesh
from strata.cli.outputs import FILE, Output, add_overwrite_option, capture_inputs, plan
from strata.core.errors import InputError
from strata.core.memory import check_fits
from strata.core.rasterize import rasterize
from strata.exchange.model_file import write_displaced_glb
from strata.model.displacement_bake import BAKE_BYTES_PER_TEXEL
from strata.model.relightable import DEFAULT_BUDGET
from strata.model.scan_model import LitPhotos, ScanConfig, build_scan_model, world_lights

DEFAULTS = ScanConfig()


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("scan", help="three-tier models from a scan and photos under known lights",
                                   description="The scan route: a high-res scan + lit photos → base mesh, "
                                               "displacement and light-dependent texture in one .glb.")
    actions = parser.add_subparsers(dest="action", required=True)
    build = actions.add_parser("build", help="scan + photos under known lights → a three-tier .glb",
                               description=__doc__.splitlines()[0].replace("``", ""))
    build.add_argument("scan", metavar="SCAN.ply", type=Path, help="the high-resolution scan (PLY, OBJ, STL, …)")
    build.add_argument("capture", metavar="CAPTURE", type=Path, help="photos with cameras (in the scan's frame) "
                                                                      "and lights")
    build.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    add_overwrite_option(build)
    build.add_argument("--faces", type=int, default=DEFAULTS.faces, metavar="N",
                       help=f"triangles of the base mesh (default {DEFAULTS.faces})")
    build.add_argument("--texture", type=int, default=DEFAULTS.texture, metavar="S",
                       help=f"atlas side in texels, shared by the displacement and the texture (default "
                            f"{DEFAULTS.texture})")
    build.add_argument("--budget", type=float, default=DEFAULT_BUDGET, metavar="B",
                       help=f"bytes per texel of the dynamic texture (default {DEFAULT_BUDGET:g})")
    build.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    if not 16 <= args.texture <= 8192:
        raise InputError("--texture", "texture", f"expected 16…8192 texels, got {args.texture}")
    if not (np.isfinite(args.budget) and args.budget > 0):
        raise InputError("--budget", "budget", f"expected a positive number of bytes per texel, got {args.budget}")
    if args.faces < 4:
        raise InputError("--faces", "faces", f"expected at least 4 triangles, got {args.faces}")
    check_fits(args.texture**2 * BAKE_BYTES_PER_TEXEL, "--texture", "texture",
               f"baking a {args.texture}×{args.texture} texture (about {BAKE_BYTES_PER_TEXEL} bytes a texel)")
    plan(args, [Output(args.output, FILE)], [args.scan, *capture_inputs(args.capture)])
    scan = read_mesh(args.scan, "SCAN")
    capture, photos, camera_lights = lit_capture(args.capture)
    source = capture.source or str(args.capture)
    if capture.masks is not None:
        masks = [capture.mask(i) for i in range(len(capture))]
    else:  # no silhouettes given: the scan's own, which the visibility test then agrees with
        masks = [rasterize(scan.positions, scan.faces, camera).mask for camera in capture.cameras]
    lit = LitPhotos(photos, masks, capture.cameras, world_lights(capture.cameras, camera_lights), source)
    print(f"capture {args.capture}: {len(photos)} photos of {photos[0].shape[1]}×{photos[0].shape[0]}; "
          f"scan {args.scan}: {len(scan.faces)} faces")
    with tqdm(total=len(photos), desc="warping photos", unit="photo", disable=None) as bar:
        model = build_scan_model(scan, lit, ScanConfig(faces=args.faces, texture=args.texture, budget=args.budget),
                                 print, bar.update, args.scan)
    dmap, appearance = model.displacement, model.appearance
    write_displaced_glb(args.output, dmap, appearance.model)
    h, w = dmap.size
    print(f"base {len(dmap.base.faces)} faces; displacement {w}×{h}, scale {dmap.scale:.4g}, "
          f"{100 * dmap.hit_fraction:.1f} % of texels hit the scan")
    print(f"appearance: {len(appearance.lights)} lights, {100 * appearance.seen_fraction:.1f} % of the surface seen "
          f"by some view; {appearance.report.summary()}")
    print("stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in model.seconds.items()))
    print(f"model {args.output}: {args.output.stat().st_size} bytes")
    return 0
