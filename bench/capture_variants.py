"""Every refinement of `strata capture` on one capture's held-out views, measured in one run (issue 12).

Variants: the hull alone (``hull``), the hull carved by multi-view stereo (``mvs``), and each with the meso tier
(``meso``, ``mvs+meso``: the full-resolution surface baked onto the ``--faces`` base as a displacement map, the
photos warped through it, DT and flat drawn by the CPU ray caster). For each variant and fold the model is built
from the training views (the basis ``strata capture`` chooses for them) and every held-out view is scored as
``strata eval views`` scores it: masked PSNR and SSIM of the 8-bit render; bytes are the texture's (VDTM: every
view's), beside the displacement's raw image bytes for the meso variants. With ``--picture`` the first fold's
first two held-out views are drawn as photo | DT of each variant.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/capture_variants.py ../shared/data/middlebury_dinoSparseRing \\
        --threshold 0.19 --holdout 4 --faces 2000 --picture bench/out/dino_variants.png
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image

from strata.capture.formats import load_capture
from strata.capture.segment import threshold_recipe
from strata.core.profile import StageLog
from strata.eval.relight import folds
from strata.eval.views import AUTO, merge, methods_for, score_views, summarize
from strata.model.capture_model import CaptureConfig, capture_surfaces, texture_views
from strata.model.depth_fusion import MVSConfig

VARIANTS = {"hull": (False, False), "mvs": (True, False), "meso": (False, True), "mvs+meso": (True, True)}


def run_variant(capture, masks, held, config: CaptureConfig, keep: int):
    """Scores (and the first ``keep`` held-out tiles) of one variant on one fold, the displacement's bytes, the
    stage log."""
    train = np.setdiff1d(np.arange(len(capture)), held)
    cams, train_masks = [capture.cameras[i] for i in train], [masks[i] for i in train]

    def photo(j: int) -> np.ndarray:
        return capture.image(int(train[j]))[..., :3]

    log = StageLog()
    mesh, full = capture_surfaces(cams, train_masks, config, log, photos=photo)
    atlas, views, _, dmap = texture_views(mesh, photo, train_masks, cams, config, log,
                                          high=full if config.meso else None)
    methods = methods_for(views, atlas.mesh, (AUTO,), displacement=dmap)
    scores, tiles = score_views(methods, [capture.cameras[i] for i in held], [capture.image(i) for i in held],
                                [masks[i] for i in held], keep=keep)
    # as the file stores them before PNG compression: 16-bit heights and two 8-bit RGB normal maps (model, tangent)
    meso_bytes = 0 if dmap is None else dmap.height.size * (2 + 3 + 3)
    return scores, tiles, meso_bytes, log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("capture", type=Path)
    parser.add_argument("--threshold", type=float, help="silhouettes by grey value > T (else the capture's masks)")
    parser.add_argument("--holdout", type=int, default=4, help="views held out per fold (rotating folds)")
    parser.add_argument("--folds", type=int, help="only the first N folds")
    parser.add_argument("--faces", type=int, default=CaptureConfig.faces)
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--picture", type=Path, help="photo | DT of each variant, first two held-out views")
    args = parser.parse_args()
    names = args.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; choose from {list(VARIANTS)}")
    capture = load_capture(args.capture)
    masks = ([threshold_recipe(capture.image(i), args.threshold) for i in range(len(capture))]
             if args.threshold is not None else capture.all_masks())
    held_folds = folds(len(capture), args.holdout)[:args.folds]
    base = CaptureConfig(faces=args.faces, memory=None)
    print(f"{args.capture.name}: {len(capture)} views, {len(held_folds)} fold(s) of {len(held_folds[0])} held out, "
          f"--faces {args.faces}")
    print(f"  {'variant':9s} {'method':16s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes':>11s} {'meso bytes':>11s}  time")
    columns = []
    for name in names:
        mvs, meso = VARIANTS[name]
        config = replace(base, mvs=MVSConfig() if mvs else None, meso=meso)
        total, meso_bytes, started = {}, 0, time.perf_counter()
        for k, held in enumerate(held_folds):
            scores, tiles, meso_bytes, _ = run_variant(capture, masks, held, config, 2 if k == 0 else 0)
            merge(total, scores)
            if k == 0:
                columns.append((name, tiles))
        seconds = time.perf_counter() - started
        for row in summarize(total):
            print(f"  {name:9s} {row['method']:16s} {row['psnr']:8.2f} {row['ssim']:7.4f} {row['bytes']:11d} "
                  f"{meso_bytes if not row['method'].startswith('VDTM') else 0:11d}  {seconds:.0f} s", flush=True)
    if args.picture is not None:
        rows = []
        for j in range(len(columns[0][1])):
            rows.append(np.concatenate([columns[0][1][j][0]] + [tiles[j][1] for _, tiles in columns], axis=1))
        args.picture.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.concatenate(rows, axis=0)).save(args.picture)
        print(f"{args.picture}: photo | DT of {', '.join(n for n, _ in columns)}")


if __name__ == "__main__":
    main()
