"""Exposure and white-balance equalization (strata/model/exposure.py) on a real capture, with and without a
simulated exposure drift.

For each held-out fold the hull, atlas and warping are made from the training views once. The training
photos are then given known per-photo, per-channel gains (log-normal, ``--drift`` σ; 0 = as shot), in linear
light, and the dynamic texture (the default basis for the training views) and the flat texture are fitted
with and without equalization. The held-out photos are scored as shot (masked PSNR / SSIM, as
``strata eval views``). It prints the table and how well the drift's gains were recovered (the estimate on
the drifted photos over the estimate on the photos as shot, against the applied gains, both normalized to a
geometric mean of 1).

    .venv/bin/python bench/exposure.py --folds 4 --drift 0,0.15
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from strata.capture.formats import load_capture
from strata.capture.segment import threshold_recipe
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.profile import StageLog
from strata.eval.relight import folds
from strata.eval.views import Method, score_views
from strata.model.capture_model import CaptureConfig, basis_for, capture_mesh, texture_views
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.exposure import corrected, estimate_exposure
from strata.model.view_dependent import fit_view_dependent, flat_model
from strata.render.scene import Scene, SceneObject
from strata.render.software import render

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def _draw(model):
    scene = Scene((SceneObject.dynamic(model),))
    return lambda camera: render(scene, camera, "object").colour


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA / "middlebury_dinoSparseRing")
    parser.add_argument("--threshold", type=float, default=0.19, help="grey threshold for silhouettes (0: the "
                        "capture's own masks)")
    parser.add_argument("--holdout", type=int, default=2)
    parser.add_argument("--folds", type=int, default=4)
    parser.add_argument("--drift", default="0,0.15", help="σ of log gains, comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    cap = load_capture(args.data)
    masks = [threshold_recipe(cap.image(i), args.threshold) for i in range(len(cap))] if args.threshold > 0 \
        else cap.all_masks()
    photos = [cap.image(i)[..., :3] for i in range(len(cap))]
    drifts = [float(d) for d in args.drift.split(",")]
    config = CaptureConfig(exposure=False)
    rows: dict[tuple[float, str], dict[str, list[float]]] = {}
    recovery = {d: [] for d in drifts}
    start = time.time()
    for held in folds(len(cap), args.holdout)[:args.folds]:
        train = np.setdiff1d(np.arange(len(cap)), held)
        cams, train_masks = [cap.cameras[i] for i in train], [masks[i] for i in train]
        mesh = capture_mesh(cams, train_masks, config, StageLog())
        basis = DynamicTextureConfig(basis=basis_for(len(train)))
        truth_none = None
        for drift in drifts:
            gains = np.exp(np.random.default_rng(args.seed + int(held[0])).normal(0, drift, (len(train), 3)))
            linear = {int(i): srgb_to_linear(photos[i] / 255.0) for i in train}

            def photo(j, gains=gains, train=train, linear=linear):
                return linear_to_srgb8(np.clip(linear[int(train[j])] * gains[j], 0, 1))

            atlas, views, _, _ = texture_views(mesh, photo, train_masks, cams, config, StageLog())
            exposure = estimate_exposure(views)
            if drift == 0:
                truth_none = exposure.gains
            else:
                applied = gains / np.exp(np.log(gains).mean(axis=0))
                found = exposure.gains / truth_none
                found /= np.exp(np.log(found).mean(axis=0))
                recovery[drift].append(float(np.abs(np.log(found / applied)).max()))
            for label, fitted in (("as shot", views), ("equalized", corrected(views, exposure))):
                dt = fit_view_dependent(fitted, atlas.mesh, basis).stored()
                flat = flat_model(fitted, atlas.mesh).stored()
                methods = [Method(f"DT {'/'.join(map(str, dt.basis_counts))}", _draw(dt), dt.nbytes()),
                           Method("flat", _draw(flat), flat.nbytes())]
                scores, _ = score_views(methods, [cap.cameras[i] for i in held], [photos[i] for i in held],
                                        [masks[i] for i in held])
                for name, s in scores.items():
                    entry = rows.setdefault((drift, f"{name.split(' ')[0]} {label}"), {"psnr": [], "ssim": []})
                    entry["psnr"] += s["psnr"]
                    entry["ssim"] += s["ssim"]
    print(f"{args.data.name}: {args.folds} fold(s) of {args.holdout} held-out views, {time.time() - start:.0f} s")
    print("| drift σ | method | PSNR dB | SSIM |")
    print("|---|---|---|---|")
    for (drift, name), s in rows.items():
        print(f"| {drift:g} | {name} | {np.mean(s['psnr']):.2f} | {np.mean(s['ssim']):.4f} |")
    for drift, errors in recovery.items():
        if errors:
            print(f"drift σ {drift:g}: largest error of a recovered gain {100 * (np.exp(max(errors)) - 1):.2f} %")


if __name__ == "__main__":
    main()
