"""Benchmark: relighting held-out lights of a synthetic light stage, and light estimation from its spheres.

The set (:mod:`strata.synthetic.light_stage`: a relief with three materials and soft cast shadows, a matte and a
chrome sphere, ``--train`` training and ``--test`` held-out lights, disjoint) is rendered into a temporary
folder and read back with :func:`strata.capture.formats.load_capture`.

(a) Every method is fitted on the training images (cropped to the relief's rectangle, decoded to linear light,
lights in the surface frame) and renders the held-out lights; PSNR and SSIM of the sRGB 8-bit renders over
the relief mask (and over each material's band), averaged over the held-out lights, and bytes per pixel of the
stored planes (see :mod:`strata.eval.relight`). Methods: the dynamic texture at Y = 1, 2, 3, 5, 8, 12, 16 (and
24, 32 to see the plateau) with U = V = 1, 2, 4, 8 basis images (capped at Y), RGB and LRGB PTM, HSH of order 2
and 3.

(b) The thesis's claim (§4.7.1: a light-varying face rendered with only 5 basis images from more than 60
samples): for each chroma setting, the smallest Y whose held-out PSNR is within 0.5 dB of the best over all Y,
and the PSNR at Y = 5; the same per material.

(c) Light directions from each image's chrome sphere (:func:`chrome_light`) and matte sphere
(:func:`matte_light`), orthographic, on the true circles, against the true directions: median and max angle.

Writes ``bench/out/light_stage.json`` and ``bench/out/light_stage.png`` (PSNR against Y, baselines as lines).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from strata.capture.formats import load_capture  # noqa: E402
from strata.capture.light_estimation import Circle, angle_deg, chrome_light, luminance, matte_light  # noqa: E402
from strata.core.colour import linear_to_srgb8, srgb_to_linear  # noqa: E402
from strata.eval.relight import (  # noqa: E402
    baseline_methods,
    dynamic_texture_method,
    masked_ssim,
    psnr,
    to_surface_frame,
)
from strata.synthetic.light_stage import INFO_FILE, MATERIALS, material_labels, write_light_stage_capture  # noqa: E402

PLATEAU_DB = 0.5


def evaluate(photos: np.ndarray, lights: np.ndarray, mask: np.ndarray, regions: dict[str, np.ndarray],
             train: np.ndarray, test: np.ndarray, method) -> dict:
    """Fit ``method`` on the train images, score its renders of the test lights (PSNR/SSIM over ``mask``,
    and PSNR over each of ``regions``)."""
    linear = srgb_to_linear(photos[train] / 255.0).astype(np.float32)
    start = time.perf_counter()
    render, nbytes = method.fit(linear, lights[train])
    fit_s = time.perf_counter() - start
    p, s, per = [], [], {k: [] for k in regions}
    for j in test:
        image = linear_to_srgb8(render(lights[j]))
        p.append(psnr(image, photos[j], mask))
        s.append(masked_ssim(image, photos[j], mask))
        for k, region in regions.items():
            per[k].append(psnr(image, photos[j], region))
    return {"method": method.name, "psnr": float(np.mean(p)), "psnr_min": float(np.min(p)),
            "ssim": float(np.mean(s)), "bytes_per_pixel": nbytes / mask.size, "fit_s": fit_s,
            "psnr_by_material": {k: float(np.mean(v)) for k, v in per.items()}}


def plateau(ys: list[int], values: list[float]) -> int:
    """The smallest basis count whose PSNR is within PLATEAU_DB of the best."""
    best = max(values)
    return next(y for y, v in zip(ys, values, strict=True) if v >= best - PLATEAU_DB)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=int, default=64)
    ap.add_argument("--test", type=int, default=16)
    ap.add_argument("--size", default="256x192", help="image width×height")
    ap.add_argument("--bases", default="1,2,3,5,8,12,16,24,32", help="Y basis counts")
    ap.add_argument("--chroma", default="1,2,4,8", help="U = V basis counts (capped at Y)")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "out")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    ys = [int(v) for v in args.bases.split(",")]
    chromas = [int(v) for v in args.chroma.split(",")]

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        folder = write_light_stage_capture(Path(tmp) / "stage", args.train, args.test, (width, height))
        render_s = time.perf_counter() - start
        capture = load_capture(folder)
        info = json.loads((folder / INFO_FILE).read_text())
        photos_full = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
        mask_full = capture.mask(0)
    names = [p.name for p in capture.images]
    train = np.array([names.index(n) for n in info["train"]])
    test = np.array([names.index(n) for n in info["test"]])
    camera_lights = np.stack([light.direction for light in capture.lights])
    surface = to_surface_frame(camera_lights)
    rows, cols = np.flatnonzero(mask_full.any(1)), np.flatnonzero(mask_full.any(0))
    box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    photos, mask = photos_full[:, box[0], box[1]], mask_full[box]
    labels = material_labels(mask.shape[1], mask.shape[0])
    regions = {name: mask & (labels == k) for k, name in enumerate(MATERIALS)}
    print(f"light stage: {len(train)} train + {len(test)} held-out lights, {width}×{height}, relief "
          f"{mask.shape[1]}×{mask.shape[0]} px, rendered in {render_s:.1f} s")

    rows_out = []
    for c in chromas:
        for y in ys:
            r = evaluate(photos, surface, mask, regions, train, test, dynamic_texture_method((y, min(c, y), min(c, y))))
            rows_out.append({**r, "Y": y, "UV": min(c, y)})
    baselines = [evaluate(photos, surface, mask, regions, train, test, m) for m in baseline_methods()]
    print(f"\n(a) held-out relighting ({len(test)} lights, over the relief mask)")
    print(f"{'method':<14} {'PSNR dB':>8} {'min':>6} {'SSIM':>7} {'B/px':>7} {'fit s':>6}   PSNR by material: "
          + " ".join(f"{m:>10}" for m in MATERIALS))
    for r in rows_out + baselines:
        print(f"{r['method']:<14} {r['psnr']:8.2f} {r['psnr_min']:6.2f} {r['ssim']:7.4f} "
              f"{r['bytes_per_pixel']:7.2f} {r['fit_s']:6.2f}                     "
              + " ".join(f"{r['psnr_by_material'][m]:10.2f}" for m in MATERIALS))

    print(f"\n(b) thesis §4.7.1: 5 basis images from > 60 samples. Plateau = best PSNR over Y; "
          f"first Y within {PLATEAU_DB} dB of it:")
    claim = []
    for k, c in enumerate(chromas):
        sub = rows_out[k * len(ys):(k + 1) * len(ys)]
        yv, pv = [r["Y"] for r in sub], [r["psnr"] for r in sub]
        entry = {"chroma": c, "plateau_psnr": max(pv), "plateau_Y": plateau(yv, pv),
                 "psnr_at_5": pv[yv.index(5)] if 5 in yv else None}
        claim.append(entry)
        at5 = f"{entry['psnr_at_5']:.2f} dB ({entry['psnr_at_5'] - entry['plateau_psnr']:+.2f})" \
            if entry["psnr_at_5"] is not None else "n/a"
        print(f"  U=V≤{c}: plateau {entry['plateau_psnr']:.2f} dB, reached (−{PLATEAU_DB} dB) at Y = "
              f"{entry['plateau_Y']}; Y = 5 gives {at5}")
        for m in MATERIALS:
            pm = [r["psnr_by_material"][m] for r in sub]
            entry[f"plateau_Y_{m}"] = plateau(yv, pm)
            entry[f"psnr_at_5_{m}"] = pm[yv.index(5)] if 5 in yv else None
            print(f"      {m:<10}: plateau {max(pm):.2f} dB, within {PLATEAU_DB} dB at Y = {plateau(yv, pm)}"
                  + (f"; Y = 5: {pm[yv.index(5)]:.2f} dB" if 5 in yv else ""))

    print("\n(c) light estimation on all images (orthographic, true circles), angle to the true direction")
    spheres = info["spheres"]
    errors = {"chrome": [], "matte": []}
    for i in range(len(capture)):
        lum = luminance(photos_full[i])
        errors["chrome"].append(float(angle_deg(chrome_light(lum, Circle(**spheres["chrome"])), camera_lights[i])))
        fit = matte_light(lum, Circle(**spheres["matte"]))
        errors["matte"].append(float(angle_deg(fit.direction, camera_lights[i])))
    estimation = {}
    for k, e in errors.items():
        estimation[k] = {"median_deg": float(np.median(e)), "max_deg": float(np.max(e)), "images": len(e)}
        print(f"  {k:<6}: median {np.median(e):.3f}°, max {np.max(e):.3f}° over {len(e)} images")

    args.out.mkdir(parents=True, exist_ok=True)
    result = {"train": len(train), "test": len(test), "size": [width, height], "render_s": render_s,
              "dynamic_texture": rows_out, "baselines": baselines, "claim": claim, "estimation": estimation,
              "estimation_errors_deg": errors}
    (args.out / "light_stage.json").write_text(json.dumps(result, indent=1))
    plot(rows_out, baselines, chromas, ys, args.out / "light_stage.png")
    print(f"\nwrote {args.out / 'light_stage.json'} and {args.out / 'light_stage.png'}")


def plot(rows: list[dict], baselines: list[dict], chromas: list[int], ys: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, c in enumerate(chromas):
        sub = rows[k * len(ys):(k + 1) * len(ys)]
        ax.plot([r["Y"] for r in sub], [r["psnr"] for r in sub], "o-", label=f"DT, U=V≤{c}")
    for b, style, colour in zip(baselines, ("--", "-.", ":", "--"), ("0.3", "0.5", "tab:purple", "tab:brown"),
                                strict=False):
        ax.axhline(b["psnr"], color=colour, linestyle=style, label=b["method"])
    ax.axvline(5, color="k", alpha=0.2)
    ax.set_xscale("log", base=2)
    ax.set_xticks(ys, [str(y) for y in ys])
    ax.set_xlabel("Y basis images")
    ax.set_ylabel("held-out PSNR (dB, relief mask)")
    ax.set_title("Light stage: held-out relighting vs basis count")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
