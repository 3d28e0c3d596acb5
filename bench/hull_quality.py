"""Quality of the visual hull on real captures: the figures issue 2 asks for, in one run.

For lego (alpha masks) and dinoSparseRing (masks by the README's threshold recipe, 0.19 / dilate 10 /
erode 7):

1. *reprojection*: the MI hull at N rasterized into every input view, IoU against that view's mask
   (mean and worst view);
2. *agreement*: volume IoU of the MI and voxel-carving hulls at the same N (exact column lengths);
3. *accuracy*: volume IoU of MI at N and of voxel carving at N against a finer hull (MI at 3N, and
   voxel carving at 2.5N as a second reference that does not favour MI). This tells which of the two
   causes their disagreement;
4. *line cache* (``--tolerances``): MI carve time and hull against the exact mode (tolerance 0) for each
   line-cache tolerance.

Quality only; speed and memory are in bench/hull.py.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from strata.capture.formats import load_capture
from strata.capture.hull import HullConfig, HullResult, visual_hull
from strata.capture.segment import threshold_recipe
from strata.eval.silhouette import reprojection_iou
from strata.eval.volume import volume_iou

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CAPTURES = {"lego": "nerf_synthetic_lego_train", "dino": "middlebury_dinoSparseRing"}


def load(name: str, data: Path) -> tuple[list, list[np.ndarray]]:
    capture = load_capture(data / CAPTURES[name])
    if name == "dino":
        return capture.cameras, [threshold_recipe(capture.image(i)) for i in range(len(capture))]
    return capture.cameras, capture.all_masks()


def vol_iou(a: HullResult, b: HullResult) -> float:
    return round(volume_iou(a.vertices, a.faces, b.vertices, b.faces, 512), 4)


def measure(name: str, n: int, data: Path, accuracy: bool) -> dict:
    cameras, masks = load(name, data)
    t0 = time.perf_counter()
    mi = visual_hull(cameras, masks, HullConfig(resolution=n))
    box = (mi.grid.lo, mi.grid.hi)
    ious = reprojection_iou(mi.mesh.positions, mi.mesh.faces, cameras, masks)
    voxel = visual_hull(cameras, masks, HullConfig(resolution=n, method="voxel", bbox=box))
    row = {"capture": name, "views": len(cameras), "n": n,
           "reprojection_iou_mean": round(float(ious.mean()), 4), "reprojection_iou_worst": round(float(ious.min()), 4),
           "worst_view": cameras[int(ious.argmin())].name, "mi_voxel_volume_iou": vol_iou(mi, voxel)}
    if accuracy:
        for method, scale in (("mi", 3.0), ("voxel", 2.5)):
            ref = visual_hull(cameras, masks, HullConfig(resolution=int(scale * n), method=method, bbox=box))
            row[f"vs_{method}_{int(scale * n)}"] = {"mi": vol_iou(mi, ref), "voxel": vol_iou(voxel, ref)}
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def tolerance_sweep(name: str, n: int, data: Path, tolerances: list[float]) -> list[dict]:
    cameras, masks = load(name, data)
    exact = visual_hull(cameras, masks, HullConfig(resolution=n, line_tolerance=0.0))
    box = (exact.grid.lo, exact.grid.hi)
    rows = []
    for tol in tolerances:
        config = HullConfig(resolution=n, line_tolerance=tol, bbox=box)
        hull = exact if tol == 0 else visual_hull(cameras, masks, config)
        ious = reprojection_iou(hull.mesh.positions, hull.mesh.faces, cameras, masks)
        rows.append({"capture": name, "n": n, "line_tolerance": tol, "carve_s": round(hull.seconds["carve"], 2),
                     "volume_iou_vs_exact": vol_iou(hull, exact), "reprojection_iou_mean": round(float(ious.mean()), 5),
                     "interpolated_vertices": hull.interpolated_vertices})
        print(f"{name} N={n} line tolerance {tol} px: carve {rows[-1]['carve_s']} s, volume IoU vs exact "
              f"{rows[-1]['volume_iou_vs_exact']}, reprojection IoU mean {rows[-1]['reprojection_iou_mean']}, "
              f"{hull.interpolated_vertices} interpolated vertices", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA, help="folder holding the shared data sets")
    parser.add_argument("--captures", default="dino,lego", help="comma-separated: dino, lego")
    parser.add_argument("--resolutions", default="256", help="comma-separated N")
    parser.add_argument("--accuracy", action="store_true", help="also compare both against finer hulls (slow)")
    parser.add_argument("--tolerances", default=None, help="comma-separated line-cache tolerances to sweep instead")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "out" / "hull_quality.json")
    args = parser.parse_args()
    rows = []
    for name in args.captures.split(","):
        for n in (int(v) for v in args.resolutions.split(",")):
            if args.tolerances is not None:
                rows += tolerance_sweep(name, n, args.data, [float(v) for v in args.tolerances.split(",")])
                continue
            row = measure(name, n, args.data, args.accuracy)
            rows.append(row)
            print(f"{name} ({row['views']} views) N={n}: reprojection IoU mean {row['reprojection_iou_mean']}, "
                  f"worst {row['reprojection_iou_worst']} ({row['worst_view']}); MI vs voxel volume IoU "
                  f"{row['mi_voxel_volume_iou']}", flush=True)
            for key, value in row.items():
                if key.startswith("vs_"):
                    print(f"    against {key[3:]}: MI {value['mi']}, voxel {value['voxel']}", flush=True)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=1))
    print(f"json: {args.json}")


if __name__ == "__main__":
    main()
