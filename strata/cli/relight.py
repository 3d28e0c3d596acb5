"""``strata relight eval CAPTURE --holdout K``: relighting quality on held-out lights (thesis ch. 4, §6.2).

CAPTURE is a fixed-camera capture with light directions: a native folder with ``lights.json``, or a UW
photometric-stereo folder (``lights.txt``). Images are held out in rotating folds of K; the dynamic texture
at several basis counts, PTM (RGB, LRGB) and hemispherical harmonics (order 2, 3) are fitted on the rest
and render the held-out lights. Prints PSNR, SSIM and bytes per pixel for each, and writes a JSON table and
a quality-vs-storage plot.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import numpy as np
from tqdm import tqdm

from strata.capture.formats import load_capture
from strata.errors import InputError, atomic_path
from strata.eval.relight import DEFAULT_BASES, baseline_methods, dynamic_texture_method, evaluate_relighting, folds


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("relight", help="textures that vary with the light: evaluate relighting",
                                   description="Relightable textures from a fixed camera under known lights.")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    ev = actions.add_parser("eval", help="held-out-light PSNR/SSIM/bytes of DT, PTM and HSH",
                            description=__doc__.splitlines()[0].replace("``", ""))
    ev.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with lights (lights.json or lights.txt)")
    ev.add_argument("--holdout", type=int, default=1, metavar="K", help="images held out per fold (default 1)")
    ev.add_argument("-o", "--output", type=Path, default=None, metavar="DIR",
                    help="folder for relight_eval.json and relight_eval.png (default: print only)")
    ev.set_defaults(func=run_eval)


def run_eval(args: argparse.Namespace) -> int:
    capture = load_capture(args.capture)
    if capture.lights is None:
        raise InputError(capture.source or args.capture, "lights", "the capture has no light directions")
    if not 1 <= args.holdout < len(capture):
        raise InputError("--holdout", "holdout", f"must be between 1 and {len(capture) - 1}")
    photos = [capture.image(i)[..., :3] for i in range(len(capture))]
    if any(p.shape != photos[0].shape for p in photos):
        raise InputError(capture.source, "images", "a fixed-camera capture needs images of one size")
    mask = capture.mask(0) if capture.masks is not None else np.ones(photos[0].shape[:2], dtype=bool)
    lights = np.array([light.direction for light in capture.lights])
    methods = [*(dynamic_texture_method(b) for b in DEFAULT_BASES), *baseline_methods()]
    with tqdm(total=len(folds(len(photos), args.holdout)) * len(methods), desc="fitting folds", unit="fit",
              leave=False, disable=None) as bar:
        rows = evaluate_relighting(photos, lights, mask, args.holdout, methods, bar.update)
    print(f"relighting {args.capture}: {len(photos)} images, {rows[0]['held_out']} held out in folds of "
          f"{args.holdout}, {int(mask.sum())} mask pixels")
    print(f"  {'method':14s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes/px':>9s}")
    for r in rows:
        print(f"  {r['method']:14s} {r['psnr']:8.2f} {r['ssim']:7.4f} {r['bytes_per_pixel']:9.2f}")
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        with atomic_path(args.output / "relight_eval.json") as tmp:
            tmp.write_text(json.dumps(rows, indent=1))
        with atomic_path(args.output / "relight_eval.png") as tmp:
            _plot(rows, str(args.capture), tmp)
        print(f"  wrote {args.output / 'relight_eval.json'} and {args.output / 'relight_eval.png'}")
    return 0


def _plot(rows: list[dict], title: str, path: Path) -> None:
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    dt = [r for r in rows if r["method"].startswith("DT")]
    ax.plot([r["bytes_per_pixel"] for r in dt], [r["psnr"] for r in dt], "o-", label="dynamic texture")
    for r in dt:
        ax.annotate(r["method"][3:], (r["bytes_per_pixel"], r["psnr"]), textcoords="offset points", xytext=(4, -10),
                    fontsize=7)
    for r in rows:
        if not r["method"].startswith("DT"):
            ax.plot(r["bytes_per_pixel"], r["psnr"], "s", label=r["method"])
    ax.set_xlabel("bytes per pixel (8-bit planes)")
    ax.set_ylabel("held-out PSNR (dB)")
    ax.set_title(f"relighting: {Path(title).name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=120)
    plt.close(fig)
