"""Benchmark: robust photometric stereo against Woodham's least squares on SynthRTI (issue 15, thesis §6.2).

For every material of SynthRTI Single/Object1 (``--data``, 8 materials), the ``Dome`` folder (49 lights) is read
with :func:`strata.capture.formats.load_capture`; its photos are decoded from sRGB to linear light and its lights,
camera-frame in the capture, are turned into the surface frame ``(x, −y, −z)``. Normals are fitted with
:func:`strata.model.photometric_stereo.l2_normals` and :func:`~strata.model.photometric_stereo.robust_normals`
(each of ``--methods``) and compared with the folder's ground-truth ``normals.png``
(:func:`~strata.model.photometric_stereo.read_normal_png`: 16-bit RGB = (n + 1) / 2, y up).

**Pixels scored.** Those where the ground truth decodes to a unit vector (within 0.1; a black background would
not) and the estimate is valid. On Object1 that is every pixel of the 320 × 320 frame: the relief fills it.

**Numbers.** Mean and median angular error (degrees) per method and material, the reduction of the mean against
L2 (``100 (1 − mean / mean_L2)``), whether each robust method meets the issue's target (mean at least 30 % below
L2 on every material), and the fit's seconds (context only). Writes ``bench/out/photometric_stereo.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from strata.capture.formats import load_capture  # noqa: E402
from strata.core.colour import srgb_to_linear  # noqa: E402
from strata.model.photometric_stereo import (  # noqa: E402
    ROBUST_METHODS,
    angular_error,
    l2_normals,
    read_normal_png,
    robust_normals,
)

DATA = REPO.parent / "shared" / "data" / "synthrti_single_object1"
TARGET = 30.0  # % below L2's mean angular error, on every material
CAMERA_TO_SURFACE = np.array([1.0, -1.0, -1.0])


def load(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Linear RGB photos (m, H, W, 3) float32 and surface-frame lights (m, 3) of an RTI folder."""
    capture = load_capture(folder)
    photos = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
    lights = np.array([light.direction for light in capture.lights]) * CAMERA_TO_SURFACE
    return srgb_to_linear(photos / 255.0).astype(np.float32), lights


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DATA, help="SynthRTI Single/Object1 folder (default: %(default)s)")
    ap.add_argument("--materials", default="1,2,3,4,5,6,7,8", help="material numbers (default: %(default)s)")
    ap.add_argument("--methods", default=",".join(ROBUST_METHODS),
                    help="robust methods to compare with L2 (default: %(default)s)")
    ap.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "photometric_stereo.json")
    args = ap.parse_args()
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in ROBUST_METHODS]
    if bad:
        ap.error(f"unknown method {bad[0]!r} (choose from {', '.join(ROBUST_METHODS)})")
    rows = []
    for k in (int(v) for v in args.materials.split(",")):
        folder = args.data / f"material{k}" / "Dome"
        if not folder.is_dir():
            raise SystemExit(f"{folder}: not found (see --data)")
        images, lights = load(folder)
        truth, truth_ok = read_normal_png(folder / "normals.png")
        row = {"material": k, "lights": len(lights), "methods": {}}
        for name in ["l2", *methods]:
            start = time.perf_counter()
            est = l2_normals(images, lights) if name == "l2" else robust_normals(images, lights, method=name)
            seconds = time.perf_counter() - start
            scored = truth_ok & est.valid
            err = angular_error(est.normals, truth)[scored]
            row["methods"][name] = {"mean": float(err.mean()), "median": float(np.median(err)),
                                    "pixels": int(scored.sum()), "seconds": seconds}
        base = row["methods"]["l2"]["mean"]
        for r in row["methods"].values():
            r["reduction_pct"] = 100.0 * (1.0 - r["mean"] / base)
        rows.append(row)
        print(f"material{k}: " + "  ".join(f"{n} {r['mean']:.2f}°" for n, r in row["methods"].items()), flush=True)

    names = ["l2", *methods]
    print(f"\nSynthRTI Object1, Dome (49 lights), angular error (degrees) against normals.png over "
          f"{rows[0]['methods']['l2']['pixels']} pixels; mean / median (reduction of the mean vs L2)\n")
    print("| material | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for row in rows:
        cells = []
        for n in names:
            r = row["methods"][n]
            change = "" if n == "l2" else f" ({r['reduction_pct']:+.0f} %)"
            cells.append(f"{r['mean']:.2f} / {r['median']:.2f}{change}")
        print(f"| {row['material']} | " + " | ".join(cells) + " |")
    verdict = {}
    for n in methods:
        worst = min(row["methods"][n]["reduction_pct"] for row in rows)
        verdict[n] = {"worst_reduction_pct": worst, "target_met": worst >= TARGET}
        seconds = np.mean([r["methods"][n]["seconds"] for r in rows])
        print(f"{n}: smallest reduction {worst:.0f} % → target (≥ {TARGET:.0f} % on every material) "
              f"{'met' if worst >= TARGET else 'NOT met'}; fit {seconds:.1f} s per material")
    print(f"l2: fit {np.mean([r['methods']['l2']['seconds'] for r in rows]):.1f} s per material")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": rows, "verdict": verdict, "target_pct": TARGET}, indent=1))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
