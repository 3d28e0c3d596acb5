"""``strata relight build|render|eval``: textures that vary with the light, from a fixed camera (thesis ch. 4).

``build CAPTURE -o MODEL.glb [--basis auto|Y,U,V] [--budget B] [--sphere KIND:cx,cy,r | --lights FILE]`` fits
the relightable dynamic texture (by default the basis counts and coefficient functions chosen on held-out
training lights, within B bytes per pixel) and writes the model file, its quad standing where the photographed
surface was in the capture's world with the capture's camera beside it (:mod:`strata.model.image_plane`);
``--lights`` takes the directions from a ``.lp`` or ``lights.json`` (a calibrated dome's, for a capture without a
sphere). ``render MODEL --light x,y,z -o OUT.png`` (or ``--lights lights.json|FILE.lp -o DIR``) relights it
through the capture's camera; ``eval`` measures relighting quality on held-out lights. Light directions are in
the capture camera's frame (x right, y down, z forward, pointing toward the light), as in ``lights.json``; the
same light in the world, as ``strata render --light`` takes it, is l_w = Rᵀ l_c (docs/conventions.md).

``strata relight eval CAPTURE --holdout K``: relighting quality on held-out lights (thesis ch. 4, §6.2).

CAPTURE is a fixed-camera capture with light directions: a native folder with ``lights.json``, a UW
photometric-stereo folder (``lights.txt``) or an RTI folder (photos + one ``.lp``). Images are held out in
rotating folds of K; the dynamic texture at several basis counts, PTM (RGB, LRGB) and hemispherical harmonics
(order 2, 3) are fitted on the rest and render the held-out lights. Prints PSNR, SSIM and bytes per pixel for
each, and writes a JSON table and a quality-vs-storage plot.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.formats.rti import read_light_file
from strata.capture.light_estimation import Circle
from strata.capture.lit_capture import fixed_camera, lit_capture
from strata.cli.outputs import FILE, FOLDER, Output, add_overwrite_option, capture_inputs, plan
from strata.cli.render import parse_vector
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path
from strata.eval.plots import plot_psnr_vs_size
from strata.eval.relight import (
    DEFAULT_BASES,
    auto_dynamic_texture_method,
    baseline_methods,
    dynamic_texture_method,
    evaluate_relighting,
    folds,
    to_surface_frame,
)
from strata.exchange.model_file import write_model_glb
from strata.exchange.scene_file import model_object
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import image_plane
from strata.model.near_lights import dome_positions, rectify_near_lights
from strata.model.orientation import capture_orientation
from strata.model.relightable import DEFAULT_BUDGET, fit_relightable_report
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene
from strata.render.techniques import names


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("relight", help="textures that vary with the light: evaluate relighting",
                                   description="Relightable textures from a fixed camera under known lights.")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    ev = actions.add_parser("eval", help="held-out-light PSNR/SSIM/bytes of DT, PTM and HSH",
                            description=__doc__.splitlines()[0].replace("``", ""))
    ev.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with lights (lights.json or lights.txt)")
    ev.add_argument("--holdout", type=int, default=1, metavar="K", help="images held out per fold (default 1)")
    ev.add_argument("--sphere", type=parse_sphere, default=None, metavar="KIND:cx,cy,r",
                    help="estimate the lights from a chrome or matte sphere in view instead of reading them")
    ev.add_argument("-o", "--output", type=Path, default=None, metavar="DIR",
                    help="folder for relight_eval.json and relight_eval.png (default: print only)")
    add_overwrite_option(ev)
    ev.set_defaults(func=run_eval)
    build = actions.add_parser("build", help="fit the relightable dynamic texture and write MODEL.glb",
                               description="Fit a dynamic texture over light directions and write the .glb.")
    build.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with lights (lights.json or lights.txt)")
    build.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    add_overwrite_option(build)
    build.add_argument("--basis", type=parse_basis, default="auto", metavar="auto|Y,U,V",
                       help="basis images per channel, or auto (default): the counts whose basis best explains "
                            "held-out training lights within --budget")
    build.add_argument("--budget", type=float, default=DEFAULT_BUDGET, metavar="B",
                       help=f"bytes per pixel the model may take with --basis auto (default {DEFAULT_BUDGET:g}, "
                            "PTM-LRGB's nine 8-bit planes)")
    source = build.add_mutually_exclusive_group()
    source.add_argument("--sphere", type=parse_sphere, default=None, metavar="KIND:cx,cy,r",
                        help="estimate the lights from a chrome or matte sphere in view instead of reading them")
    source.add_argument("--lights", type=Path, default=None, metavar="FILE.lp|lights.json",
                        help="take the light directions from this file (e.g. a dome's calibrated .lp) instead of the "
                             "capture's own: matched to the photos by file name, or in order when it names none of "
                             "them")
    build.add_argument("--dome-radius", type=float, default=None, metavar="R",
                       help="the lights are points on a dome of radius R centred over the photographed area (a near "
                            "dome): each pixel's own light direction and falloff are corrected before the fit. R is "
                            "in --image-width's unit, or the model's world units without it")
    build.add_argument("--image-width", type=float, default=None, metavar="W",
                       help="the width the photo covers on the object, in --dome-radius's unit (e.g. mm)")
    build.set_defaults(func=run_build)
    render = actions.add_parser("render", help="relight MODEL.glb for one light or a lights.json",
                                description="Render a relightable model under new light directions.")
    render.add_argument("model", metavar="MODEL.glb", type=Path)
    group = render.add_mutually_exclusive_group(required=True)
    group.add_argument("--light", type=parse_vector, metavar="x,y,z",
                       help="one light direction in the capture camera's frame (x right, y down, z forward, toward "
                            "the light), as lights.json has it; strata render takes the same light in the world")
    group.add_argument("--lights", type=Path, metavar="lights.json|FILE.lp",
                       help="one PNG per entry, named by its photo")
    render.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png|DIR",
                        help="a PNG file with --light, a new (or empty) folder with --lights")
    add_overwrite_option(render)
    render.add_argument("--technique", choices=names("surface"), default="software",
                        help="the CPU reference (default) or a GPU technique; all draw the model from its "
                             "capture's camera, pixel for pixel")
    render.set_defaults(func=run_render)


def parse_basis(text: str) -> tuple[int, int, int] | str:
    if text == "auto":
        return text
    try:
        counts = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three whole numbers Y,U,V, got {text!r}") from None
    if len(counts) != 3 or min(counts) < 0:
        raise argparse.ArgumentTypeError(f"expected three counts ≥ 0, got {text!r}")
    return counts


def parse_sphere(text: str) -> tuple[str, Circle]:
    kind, _, rest = text.partition(":")
    try:
        cx, cy, r = (float(v) for v in rest.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected chrome:cx,cy,r or matte:cx,cy,r, got {text!r}") from None
    if kind not in ("chrome", "matte"):
        raise argparse.ArgumentTypeError(f"sphere kind must be chrome or matte, got {kind!r}")
    return kind, Circle(cx, cy, r)


def run_build(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    if not (args.budget > 0 and np.isfinite(args.budget)):
        raise InputError("--budget", "budget", f"expected a positive number of bytes per pixel, got {args.budget}")
    plan(args, [Output(args.output, FILE)], [*capture_inputs(args.capture), args.lights])
    for name in ("dome_radius", "image_width"):
        value = getattr(args, name)
        if value is not None and not (np.isfinite(value) and value > 0):
            raise InputError(f"--{name.replace('_', '-')}", name, f"expected a positive length, got {value}")
    if args.image_width is not None and args.dome_radius is None:
        raise InputError("--image-width", "image_width", "only means something with --dome-radius")
    capture, photos, lights = lit_capture(args.capture, args.sphere, args.lights)
    auto = args.basis == "auto"
    if not auto and max(args.basis) >= len(photos):
        raise InputError("--basis", "basis", f"at most {len(photos) - 1} basis images from {len(photos)} images")
    plane = image_plane(fixed_camera(capture))
    quad = plane.quad()
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    surface_lights = to_surface_frame(lights)
    near = None
    if args.dome_radius is not None:
        linear, surface_lights, near = _rectified(linear, surface_lights, quad, args.dome_radius, args.image_width)
    config = DynamicTextureConfig() if auto else DynamicTextureConfig(basis=args.basis)
    model, report = fit_relightable_report(linear, surface_lights, config, basis="auto" if auto else None,
                                           budget=args.budget)
    record = report.record() if near is None else {**report.record(), "nearLights": near}
    stored = replace(model.stored(), mesh=quad, fit=record)
    write_model_glb(args.output, stored, capture_orientation([plane.camera], plane.translation), plane)
    print(f"relightable model {args.output}: {len(photos)} images, basis {'/'.join(map(str, model.basis_counts))}, "
          f"{args.output.stat().st_size} bytes ({model.nbytes() / photos[0][..., 0].size:.2f} B/px in planes)")
    print(f"  {report.summary()}")
    depth = "the world origin's depth" if plane.depth_source == "capture" else "default depth: longer side 1 unit"
    print(f"  placed in the capture's world: the image plane at depth {plane.depth:.4g} ({depth}), the capture's "
          "camera beside it")
    return 0


def _rectified(images: np.ndarray, lights: np.ndarray, quad, radius: float, width: float | None
               ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Near-lit images turned into the distant-lit ones the fit expects (:mod:`strata.model.near_lights`): the
    lights at ``radius`` (in ``width``'s unit, or the quad's) from the centre of the quad."""
    lo, hi = quad.bounds()
    centre = (lo + hi) / 2
    radius_model = radius if width is None else radius * float(hi[0] - lo[0]) / width
    extent = (lo[0] - centre[0], hi[0] - centre[0], lo[1] - centre[1], hi[1] - centre[1])
    half_diagonal = float(np.hypot(hi[0] - lo[0], hi[1] - lo[1])) / 2
    if radius_model <= half_diagonal:
        scale = 1.0 if width is None else width / float(hi[0] - lo[0])
        raise InputError("--dome-radius", "dome_radius", f"a dome of radius {radius:g} does not reach over the "
                         f"photographed area (its half-diagonal is {half_diagonal * scale:.4g} in the same unit)")
    with tqdm(total=1, desc="near lights: per-pixel directions", leave=False, disable=None):
        rectified, nominal = rectify_near_lights(images, dome_positions(lights, radius_model), extent=extent)
    worst = np.degrees(float(np.arctan(half_diagonal / radius_model)))
    relative = radius_model / max(hi[0] - lo[0], hi[1] - lo[1])
    print(f"  near lights: a dome of radius {radius:g}{'' if width is None else f' (image width {width:g})'}, "
          f"{relative:.3g}× the image's longer side; directions corrected per pixel (up to about {worst:.0f}° at "
          "the corners) and the falloff 1/r²")
    return rectified, nominal, {"domeRadius": radius_model, "falloff": True, "method": "rbf"}


def run_render(args: argparse.Namespace) -> int:
    plan(args, [Output(args.output, FILE if args.light is not None else FOLDER)], [args.model, args.lights])
    obj, stored = model_object(args.model)  # placed on its image plane, displaced when it is a relief
    if stored.plane is None:
        raise InputError(args.model, "model", "not a relightable model (a texture that varies with the light, "
                         "from strata relight build): render it with strata render")
    if args.light is not None:
        jobs = [(args.light, args.output, "--light")]
    else:
        jobs = [(light.direction, args.output / Path(light.file).with_suffix(".png").name, f"{light.file}.direction")
                for light in read_light_file(args.lights)]
    for direction, _, field in jobs:
        if not direction[2] < 0:
            raise InputError(args.lights or "--light", field, "the light is behind the surface (need z < 0: toward "
                             "the camera side)")
    plane = stored.plane

    def scene(direction: np.ndarray) -> Scene:
        return Scene((obj,), (DirectionalLight(plane.world_light(direction)),))

    renderer = FrameRenderer(args.technique, "object")
    try:
        renderer.check(scene(jobs[0][0]), args.model)
        with atomic_path(args.output) as tmp:
            if args.lights is not None:
                tmp.mkdir()
            for direction, out, _ in jobs:
                target = tmp if args.light is not None else tmp / out.name
                write_png(target, linear_to_srgb8(renderer.render(scene(direction), plane.camera).colour))
    finally:
        renderer.release()
    print(f"rendered {len(jobs)} image{'s' if len(jobs) != 1 else ''} -> {args.output}")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    if args.output is not None:
        plan(args, [Output(args.output, FOLDER)], capture_inputs(args.capture))
    capture, photos, lights = lit_capture(args.capture, args.sphere)
    if not 1 <= args.holdout < len(capture):
        raise InputError("--holdout", "holdout", f"must be between 1 and {len(capture) - 1}")
    mask = capture.mask(0) if capture.masks is not None else np.ones(photos[0].shape[:2], dtype=bool)
    methods = [auto_dynamic_texture_method(), *(dynamic_texture_method(b) for b in DEFAULT_BASES),
               *baseline_methods()]
    with tqdm(total=len(folds(len(photos), args.holdout)) * len(methods), desc="fitting folds", unit="fit",
              leave=False, disable=None) as bar:
        rows = evaluate_relighting(photos, lights, mask, args.holdout, methods, bar.update)
    print(f"relighting {args.capture}: {len(photos)} images, {rows[0]['held_out']} held out in folds of "
          f"{args.holdout}, {int(mask.sum())} mask pixels")
    print(f"  {'method':14s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes/px':>9s}")
    for r in rows:
        print(f"  {r['method']:14s} {r['psnr']:8.2f} {r['ssim']:7.4f} {r['bytes_per_pixel']:9.2f}")
    if args.output is not None:
        with atomic_path(args.output) as tmp:
            tmp.mkdir()
            (tmp / "relight_eval.json").write_text(json.dumps(rows, indent=1))
            plot_psnr_vs_size(rows, tmp / "relight_eval.png", f"relighting: {args.capture.name}", "bytes_per_pixel",
                              "bytes per pixel (8-bit planes)")
        print(f"  wrote {args.output / 'relight_eval.json'} and {args.output / 'relight_eval.png'}")
    return 0
