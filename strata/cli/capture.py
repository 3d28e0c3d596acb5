"""``strata capture CAPTURE -o MODEL.glb``: the whole capture system in one command (thesis §6.1.2).

Silhouettes come from the capture (mask files or the images' alpha), ``--masks DIR`` (as ``strata segment``
writes them) or ``--threshold T`` (grey > T, the Middlebury recipe for dark backgrounds). Then: the visual
hull by marching intersections, decimation to ``--faces``, a texture atlas at the photos' footprint (at most
``--texture`` texels a side), occlusion-aware warping of every photo, and the view-dependent dynamic texture
with ``--basis`` Y,U,V images. Prints the time, peak memory and bytes of every stage.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.capture import Capture, with_mask_folder
from strata.capture.formats import load_capture
from strata.capture.segment import threshold_recipe
from strata.cli.relight import parse_basis
from strata.core.errors import InputError, atomic_path
from strata.exchange.glb import write_model_glb
from strata.model.capture_model import CaptureConfig, build_capture_model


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
    parser.add_argument("--missing", choices=("mean", "em"), default="mean",
                        help="texels a view does not see: mean fill or EM (weighted) PCA")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("capture", help="photos → hull → atlas → view-dependent dynamic texture (.glb)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("capture", metavar="CAPTURE", type=Path, help="capture folder (any supported layout)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    parser.add_argument("--basis", type=parse_basis, default=CaptureConfig.basis, metavar="Y,U,V",
                        help="basis images per channel (default 16,4,4)")
    add_capture_options(parser)
    parser.set_defaults(func=run)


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


def config_of(args: argparse.Namespace, basis: tuple[int, int, int] = CaptureConfig.basis) -> CaptureConfig:
    if args.faces < 4 or args.texture < 16:
        raise InputError("--faces" if args.faces < 4 else "--texture", "value", "need --faces ≥ 4, --texture ≥ 16")
    return CaptureConfig(resolution=args.resolution, faces=args.faces, texture=args.texture, basis=basis,
                         missing=args.missing)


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
    capture = load_capture(args.capture)
    config = config_of(args, args.basis)
    if max(config.basis) >= len(capture):
        raise InputError("--basis", "basis", f"at most {len(capture) - 1} basis images from {len(capture)} views")
    masks = silhouettes(capture, args)
    bars = StageBars()
    try:
        result = build_capture_model(lambda i: capture.image(i)[..., :3], masks, capture.cameras, config, bars,
                                     capture.source)
    finally:
        bars.close()
    with result.log.stage("write") as entry:
        write_model_glb(args.output, result.model)
        entry["bytes"] = args.output.stat().st_size
    print(f"model {args.output}: {len(capture)} views, {len(result.model.mesh.faces)} faces, "
          f"{result.atlas.summary()}, basis {'/'.join(map(str, result.model.basis_counts))}")
    for line in result.log.table():
        print(line)
    summary = args.output.with_suffix(".json")
    with atomic_path(summary) as tmp:
        tmp.write_text(json.dumps({"stages": result.log.stages, "atlas": result.atlas.summary()}, indent=1))
    return 0
