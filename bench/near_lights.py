"""Benchmark: relightable models fitted on near-lit (dome) images, raw against rectified to distant lights.

The synthetic light stage (:mod:`strata.synthetic.light_stage`) renders the relief under point lights on a
dome of radius R (in relief widths: the relief's longer side is 1 unit) at the ``--train`` training
directions, and under distant lights at the ``--test`` held-out directions. Every row fits a relightable
model (:func:`strata.model.relightable.fit_relightable_report`, automatic basis within ``--budget`` bytes per
pixel, coefficient functions chosen by validation) on the relief crop of the training images and renders the
held-out directions, scored against the distant-lit renders: masked PSNR of the sRGB 8-bit images,
averaged over the held-out lights. Rows:

* ``raw``: the near-lit images labelled with their nominal directions (as from the centre);
* ``falloff``: only the 1/r² falloff corrected;
* ``rbf`` and ``ptm``: :func:`strata.model.near_lights.rectify_near_lights` with that method;
* ``distant`` (the ceiling, measured once): the training images rendered with distant lights.

``rect dB`` is how close the (rectified) training images come to the distant-lit ones (PSNR, sRGB 8-bit,
mean over the training images). ``max °`` is the largest angle between a texel's light direction and the
nominal one at that radius. Writes ``bench/out/near_lights.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small eigh is far slower with OpenBLAS threads

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from strata.core.colour import linear_to_srgb8  # noqa: E402
from strata.eval.relight import psnr  # noqa: E402
from strata.model.near_lights import dome_positions, rectify_near_lights, texel_lights, texel_points  # noqa: E402
from strata.model.relightable import DEFAULT_BUDGET, fit_relightable_report  # noqa: E402
from strata.synthetic.light_stage import light_directions, render_light_stage, scene_layout  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=int, default=48, help="training lights (near-lit)")
    ap.add_argument("--test", type=int, default=16, help="held-out lights (distant-lit)")
    ap.add_argument("--size", default="256x192", help="image width×height (the relief is cropped from it)")
    ap.add_argument("--radii", default="1.0,1.5,3.0", help="dome radii, in relief widths")
    ap.add_argument("--methods", default="rbf,ptm", help="rectification methods")
    ap.add_argument("--budget", type=float, default=DEFAULT_BUDGET, help="bytes per pixel of the automatic basis")
    ap.add_argument("--seed", type=int, default=0, help="the light spiral's seed")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "out")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    radii = [float(r) for r in args.radii.split(",")]
    methods = [m for m in args.methods.split(",") if m]
    size = (width, height)
    c0, r0, c1, r1 = scene_layout(width, height)["relief"]

    def crop(image: np.ndarray) -> np.ndarray:
        return image[r0:r1, c0:c1].astype(np.float32)

    train, test = light_directions(args.train, args.test, args.seed)
    start = time.perf_counter()
    held = np.stack([linear_to_srgb8(crop(render_light_stage(d, size))) for d in test])
    distant = np.stack([crop(render_light_stage(d, size)) for d in train])
    distant8 = np.stack([linear_to_srgb8(im) for im in distant])
    render_s = time.perf_counter() - start
    mask = np.ones(held.shape[1:3], dtype=bool)
    points = texel_points(held.shape[1:3])
    print(f"near lights: {len(train)} training (near-lit) + {len(test)} held-out (distant) lights, {width}×{height}, "
          f"relief {c1 - c0}×{r1 - r0} px, budget {args.budget:g} B/px; distant renders {render_s:.1f} s")

    def row(name: str, radius: float | None, images: np.ndarray, lights: np.ndarray, rect_s: float | None) -> dict:
        start = time.perf_counter()
        model, report = fit_relightable_report(images, lights, basis="auto", budget=args.budget)
        model = model.stored()
        fit_s = time.perf_counter() - start
        scores = [psnr(linear_to_srgb8(model.texture_at(d)), held[j], mask) for j, d in enumerate(test)]
        rect = float(np.mean([psnr(linear_to_srgb8(a), b, mask) for a, b in zip(images, distant8, strict=True)]))
        return {"row": name, "radius": radius, "psnr": float(np.mean(scores)), "psnr_min": float(np.min(scores)),
                "rect_psnr": rect, "rectify_s": rect_s, "fit_s": fit_s, "basis": list(report.basis),
                "coefficients": report.coefficients}

    results = []
    ceiling = row("distant", None, distant, train, None)
    header = (f"{'R':>5} {'max °':>6} {'row':<8} {'PSNR dB':>8} {'min':>6} {'Δ ceil':>7} {'rect dB':>8} "
              f"{'rect s':>7} {'fit s':>6}  basis  coefficients")
    print("\n" + header)

    def show(r: dict, spread: float | None) -> None:
        radius = "" if r["radius"] is None else f"{r['radius']:g}"
        angle = "" if spread is None else f"{spread:.1f}"
        rect_s = "" if r["rectify_s"] is None else f"{r['rectify_s']:.2f}"
        print(f"{radius:>5} {angle:>6} {r['row']:<8} {r['psnr']:8.2f} {r['psnr_min']:6.2f} "
              f"{r['psnr'] - ceiling['psnr']:+7.2f} {r['rect_psnr']:8.2f} {rect_s:>7} {r['fit_s']:6.2f}  "
              f"{'/'.join(map(str, r['basis'])):<6} {r['coefficients']}")

    show(ceiling, None)
    for radius in radii:
        positions = dome_positions(train, radius)
        near = np.stack([crop(render_light_stage(p, size, point_light=True)) for p in positions])
        dirs, gain = texel_lights(positions, points)
        spread = float(np.degrees(np.arccos(np.clip(np.einsum("mhwc,mc->mhw", dirs, train), -1.0, 1.0))).max())
        rows = [row("raw", radius, near, train, None)]
        start = time.perf_counter()
        falloff = near * gain[..., None].astype(np.float32)
        rows.append(row("falloff", radius, falloff, train, time.perf_counter() - start))
        for method in methods:
            start = time.perf_counter()
            rect, nominal = rectify_near_lights(near, positions, method=method)
            rows.append(row(method, radius, rect, nominal, time.perf_counter() - start))
        for r in rows:
            r["max_angle_deg"] = spread
            show(r, spread)
        results.extend(rows)

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "near_lights.json"
    path.write_text(json.dumps({"train": len(train), "test": len(test), "size": [width, height],
                                "relief": [c1 - c0, r1 - r0], "budget": args.budget, "ceiling": ceiling,
                                "rows": results}, indent=1))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
