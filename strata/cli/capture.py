"""``strata capture CAPTURE -o MODEL.glb``: the whole capture system in one command (thesis §6.1.2).

Silhouettes come from the capture (mask files or the images' alpha), ``--masks DIR`` (as ``strata segment``
writes them) or ``--threshold T`` (grey > T, the Middlebury recipe for dark backgrounds). Then: the visual
hull by marching intersections, decimation to ``--faces``, a texture atlas at the photos' footprint (at most
``--texture`` texels a side), occlusion-aware warping of every photo, each photo's exposure and white balance
equalized (``--no-exposure``: as shot), and the view-dependent dynamic texture
with ``--basis`` Y,U,V images. The texture stages stream the views (one photo decoded and warped at a time,
kept in a scratch file) and hold at most ``--memory`` (:mod:`strata.model.texture_memory`), saying how they
split the work. Prints the time, peak memory and bytes of every stage and the largest peak (also in
MODEL.json), and the capture's up axis (from the cameras), which the model file's root node turns to glTF's +Y
up.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.capture import Capture, with_mask_folder
from strata.capture.formats import load_capture
from strata.capture.segment import RECIPE_DILATE, RECIPE_ERODE, threshold_recipe
from strata.cli.outputs import FILE, Output, add_overwrite_option, capture_inputs, plan
from strata.cli.relight import parse_basis
from strata.core.errors import InputError
from strata.core.memory import parse_size, size_text
from strata.core.outputs import atomic_path
from strata.core.profile import StageLog
from strata.eval.silhouette import reprojection_iou
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.model.capture_model import FULL_CHROMA_SIDE, LARGEST_BASIS, CaptureConfig, basis_for, build_capture_model
from strata.model.depth_fusion import MVSConfig
from strata.model.plane_sweep import SweepConfig
from strata.model.silhouette_offset import MAX_OFFSET, without_margin
from strata.model.texture_memory import PHOTO_BYTES_PER_PIXEL


def add_capture_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--masks", type=Path, metavar="DIR", help="silhouettes from this folder (strata segment)")
    parser.add_argument("--threshold", type=float, metavar="T",
                        help="silhouettes by grey value > T (0..1, then dilate 10 / erode 7 px), for dark backgrounds")
    parser.add_argument("--resolution", type=int, default=CaptureConfig.resolution, metavar="N",
                        help=f"hull rays per axis (default {CaptureConfig.resolution})")
    parser.add_argument("--faces", type=int, default=CaptureConfig.faces, metavar="F",
                        help=f"triangles after simplification (default {CaptureConfig.faces})")
    parser.add_argument("--texture", type=int, default=CaptureConfig.texture, metavar="S",
                        help=f"largest texture side in texels (default {CaptureConfig.texture})")
    parser.add_argument("--chroma-factor", type=int, choices=(1, 2), default=None, metavar="F",
                        help=f"the dynamic texture's U and V planes at 1/F of the luma's resolution (1 or 2; default 1 "
                             f"up to a {FULL_CHROMA_SIDE}² atlas, 2 beyond)")
    parser.add_argument("--missing", choices=("mean", "em"), default="mean",
                        help="texels a view does not see: mean fill or EM (weighted) PCA")
    parser.add_argument("--no-exposure", dest="exposure", action="store_false",
                        help="fit the photos as they are, without equalizing their exposure and white balance")
    parser.add_argument("--camera-space", action="store_true",
                        help="fit the dynamic texture to the photos' pixels (each texel weighted by the pixels it "
                             "covers) instead of the texels")
    parser.add_argument("--mvs", action=argparse.BooleanOptionalAction, default=True,
                        help="carve the hull where multi-view stereo (plane sweep, ZNCC) sees empty space (default; "
                        "--no-mvs: the visual hull alone)")
    parser.add_argument("--mvs-rounds", type=int, default=MVSConfig.rounds, metavar="N",
                        help=f"with --mvs: sweeps and carvings (default {MVSConfig.rounds}; each after the first "
                             "searches from the carved surface and takes its occlusions from it)")
    parser.add_argument("--mvs-windows", choices=("slanted", "fronto"), default="slanted",
                        help="with --mvs: matching windows on the surface's tangent planes (default) or "
                             "fronto-parallel")
    parser.add_argument("--offset", type=offset_value, default=None, metavar="auto|T",
                        help="move the decimated surface T grid spacings along its normals to fit the silhouettes "
                             f"(-{MAX_OFFSET}..{MAX_OFFSET}, negative inward; default auto: the T of least "
                             "silhouette mismatch in the photos; 0: off)")
    parser.add_argument("--meso", action="store_true",
                        help="three tiers: bake the full-resolution surface (the hull's, or the carved one with --mvs) "
                             "onto the --faces base as a displacement map, and warp the photos through it")


def offset_value(text: str) -> float | None:
    """``--offset``: None for auto, else grid spacings in −MAX_OFFSET..MAX_OFFSET."""
    if text == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not -MAX_OFFSET <= value <= MAX_OFFSET:
        raise argparse.ArgumentTypeError(f"expected auto or grid spacings in -{MAX_OFFSET}..{MAX_OFFSET}, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("capture", help="photos → hull → atlas → view-dependent dynamic texture (.glb)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("capture", metavar="CAPTURE", type=Path, help="capture folder (any supported layout)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb",
                        help="the model file; its stage table goes beside it as MODEL.json")
    add_overwrite_option(parser)
    parser.add_argument("--basis", type=parse_basis, default=None, metavar="Y,U,V",
                        help=f"basis images per channel (default {','.join(map(str, LARGEST_BASIS))}, fewer with fewer "
                             f"views: Y = min({LARGEST_BASIS[0]}, views − 1), U = V = min({LARGEST_BASIS[1]}, ⌈Y/2⌉))")
    parser.add_argument("--memory", type=memory_size, default=DEFAULT_MEMORY, metavar="SIZE",
                        help=f"memory the texture stages may hold (e.g. 1500M, 4G; default "
                             f"{size_text(DEFAULT_MEMORY)}): the views stream through scratch files in TMPDIR, the "
                             "fit's stacks too where they do not fit")
    add_unlit_option(parser)
    add_capture_options(parser)
    parser.set_defaults(func=run)


def add_unlit_option(parser: argparse.ArgumentParser) -> None:
    """``--unlit``, for the commands that write a model file (not ``strata eval views``)."""
    parser.add_argument("--unlit", action="store_true",
                        help="mark the material KHR_materials_unlit, so glTF viewers (three.js, Blender, "
                             "model-viewer) draw the texture with the photos' own shading instead of lighting it "
                             "again")


# The texture stages' default bound: lego's 100 views at 800² (a 1008² atlas) fit their stacks in it in one pass.
DEFAULT_MEMORY = 2 << 30


def memory_size(text: str) -> int:
    try:
        return parse_size(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size such as 1500M or 2G, got {text!r}") from None


def silhouettes(capture: Capture, args: argparse.Namespace) -> list[np.ndarray]:
    """The capture's silhouettes as the options say."""
    if args.masks is not None and args.threshold is not None:
        raise InputError("--masks", "masks", "give --masks or --threshold, not both")
    if args.masks is not None:
        capture = with_mask_folder(capture, args.masks)
    if args.threshold is not None:
        if not 0 < args.threshold < 1:
            raise InputError("--threshold", "threshold", f"expected a grey level in (0, 1), got {args.threshold}")
        return [threshold_recipe(capture.image(i), args.threshold) for i in tqdm(
            range(len(capture)), desc="silhouettes", unit="view", leave=False, disable=None)]
    return capture.all_masks()


def config_of(args: argparse.Namespace, basis: tuple[int, int, int] | None = None) -> CaptureConfig:
    if args.faces < 4 or args.texture < 16:
        raise InputError("--faces" if args.faces < 4 else "--texture", "value", "need --faces ≥ 4, --texture ≥ 16")
    return CaptureConfig(resolution=args.resolution, faces=args.faces, texture=args.texture, basis=basis,
                         missing=args.missing, exposure=args.exposure, chroma_factor=args.chroma_factor,
                         mvs=mvs_config(args) if getattr(args, "mvs", False) else None,
                         camera_space=getattr(args, "camera_space", False), meso=getattr(args, "meso", False),
                         offset=getattr(args, "offset", None),
                         mask_margin=RECIPE_DILATE - RECIPE_ERODE if args.threshold is not None else 0)


def mvs_config(args: argparse.Namespace) -> MVSConfig:
    """The refinement the ``--mvs*`` options ask for (``strata batch`` passes none of the sub-options)."""
    windows = getattr(args, "mvs_windows", "slanted")
    return MVSConfig(SweepConfig(slanted=windows == "slanted"), rounds=getattr(args, "mvs_rounds", MVSConfig.rounds))


# A view whose mask the model's silhouette matches worse than this is named (its mask or camera disagrees with
# the others, or the object left its frame on a side the others do not constrain).
MIN_IOU = 0.9
NAMED_VIEWS = 5


def silhouette_check(mesh, cameras, masks, log: StageLog | None = None, what: str = "hull", stage: str = "check",
                     against: str = "") -> tuple[np.ndarray, str]:
    """Per view, the reprojection IoU of ``mesh`` (``what``: the decimated hull, or the refined surface) against
    the silhouettes (timed as ``stage``; ``against`` says which masks where they are not the given ones), and one
    line saying how they agree: the mean and the worst view, or which views are below :data:`MIN_IOU`."""
    if log is None:
        log = StageLog()
    with log.stage(stage) as entry:
        ious = reprojection_iou(mesh.positions, mesh.faces, cameras, masks)
        entry["min_iou"] = round(float(ious.min()), 4)
    names = [c.name or f"view {i}" for i, c in enumerate(cameras)]
    worst = int(np.argmin(ious))
    line = (f"silhouettes: {what} reprojection IoU{against} mean {ious.mean():.3f}, lowest {ious[worst]:.3f} "
            f"({names[worst]})")
    low = np.flatnonzero(ious < MIN_IOU)
    if len(low):
        low = low[np.argsort(ious[low])]
        shown = ", ".join(f"{names[i]} {ious[i]:.2f}" for i in low[:NAMED_VIEWS])
        more = f", and {len(low) - NAMED_VIEWS} more" if len(low) > NAMED_VIEWS else ""
        line = (f"silhouettes disagree: the {what}'s reprojection IoU{against} is below {MIN_IOU} in {len(low)} of "
                f"{len(ious)} views ({shown}{more}; mean {ious.mean():.3f}): check those masks and cameras")
    return ious, line


class StageBars:
    """One progress bar per stage that reports progress (hull views, warped views)."""

    def __init__(self) -> None:
        self.bars: dict[str, tqdm] = {}

    def __call__(self, stage: str, n: int, total: int) -> None:
        if stage not in self.bars:
            self.bars[stage] = tqdm(total=total, desc=stage, unit="view", leave=False, disable=None)
        self.bars[stage].update(n)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    summary = args.output.with_suffix(".json")
    plan(args, [Output(args.output, FILE), Output(summary, FILE)], [*capture_inputs(args.capture), args.masks])
    capture = load_capture(args.capture)
    config = config_of(args, args.basis)
    if config.basis is not None and max(config.basis) >= len(capture):
        raise InputError("--basis", "basis", f"at most {len(capture) - 1} basis images from {len(capture)} views")
    config = replace(config, memory=getattr(args, "memory", DEFAULT_MEMORY))  # strata batch passes no --memory
    largest = max(capture.cameras, key=lambda c: c.width * c.height)
    least = PHOTO_BYTES_PER_PIXEL * largest.width * largest.height
    if config.memory < least:  # before the hull: the texture stages would refuse it only minutes later
        raise InputError("--memory", "memory", f"{size_text(config.memory)} cannot hold one view: warping a "
                         f"{largest.width}×{largest.height} photo needs at least {size_text(least)}")
    masks = silhouettes(capture, args)
    bars = StageBars()
    try:
        result = build_capture_model(lambda i: capture.image(i)[..., :3], masks, capture.cameras, config, bars,
                                     capture.source)
    finally:
        bars.close()
    final = "hull" if result.hull is None else "refined surface"  # what the model's mesh is
    fitted, against = masks, ""  # the refined surface was fitted to the object's outline, inside a recipe's margin
    if result.hull is not None and config.mask_margin:
        fitted = without_margin(masks, config.mask_margin)
        against = f" against the masks less their {config.mask_margin}-px margin"
    checks = {final: silhouette_check(result.model.mesh, capture.cameras, fitted, result.log, final, against=against)}
    if result.hull is not None:  # and the hull stereo carved, where a wrong camera or mask shows first
        checks = {"hull": silhouette_check(result.hull, capture.cameras, masks, result.log, "hull", "hull check"),
                  **checks}
    with result.log.stage("write") as entry:
        if result.displacement is not None:
            write_displaced_glb(args.output, result.displacement, result.model, result.orientation,
                                unlit=args.unlit)
        else:
            write_model_glb(args.output, result.model, result.orientation, unlit=args.unlit)
        entry["bytes"] = args.output.stat().st_size
    counts = result.model.basis_counts
    flat = [name for name, k, asked in zip("YUV", counts, basis_for(len(capture)), strict=True) if asked and not k] \
        if config.basis is None else []
    print(f"model {args.output}: {len(capture)} views, {len(result.model.mesh.faces)} faces, "
          f"{result.atlas.summary()}, basis {'/'.join(map(str, counts))}"
          + (f" ({' and '.join(flat)} hardly vary with the view: their mean alone)" if flat else ""))
    if result.displacement is not None:
        dmap = result.displacement
        print(f"  meso: displacement {dmap.size[1]}×{dmap.size[0]}, scale {dmap.scale:.4g}, "
              f"{100 * dmap.hit_fraction:.1f} % of texels hit the full-resolution surface")
    print(f"  {result.orientation.summary()}")
    if result.exposure is not None:
        print(f"  {result.exposure.summary()}")
    for _, line in checks.values():
        print(f"  {line}")
    if "split" in result.log.stages.get("texture", {}):
        print(f"  {result.log.stages['texture']['split']}")
    for line in result.log.table():
        print(line)
    peak, stage = max((e["peak_mb"], name) for name, e in result.log.stages.items())
    print(f"  peak memory {peak:.0f} MB ({stage})")
    with atomic_path(summary) as tmp:
        up = result.orientation.up
        tmp.write_text(json.dumps({"stages": result.log.stages, "peak_mb": round(peak), "atlas": result.atlas.summary(),
                                   "up": None if up is None else [float(v) for v in up],
                                   "exposure_gains": None if result.exposure is None else {
                                       c.name: [round(float(g), 4) for g in gains]
                                       for c, gains in zip(capture.cameras, result.exposure.gains, strict=True)},
                                   **{("reprojection_iou" if what == final else "hull_reprojection_iou"):
                                      {c.name: round(float(v), 4) for c, v in zip(capture.cameras, ious, strict=True)}
                                      for what, (ious, _) in checks.items()}},
                                  indent=1))
    return 0
