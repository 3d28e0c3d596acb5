"""`strata cameras` on Middlebury's dino ring (16 photos) against Middlebury's own calibration (issue 17).

Each row runs :func:`strata.capture.colmap_cameras.estimate_cameras` with one configuration (Middlebury's
``_par.txt`` is never given to it) and compares the registered views with Middlebury's cameras: views
registered, the focal length's error (median f_x against Middlebury's f_x = 3310.4), the camera centres'
error after the best similarity (mean and max, in % of the ring's radius), the mean reprojection error, the
mapper's models before merging, the turntable adjustment (kept or not, and the free cameras' error), the
silhouette agreement of the cameras (visual hull of the ``--threshold 0.19`` silhouettes at 96 rays per axis,
reprojection IoU mean / min over the views; printed first for Middlebury's own cameras) and the time.
Targets: ≥ 14 of 16 views, focal within 5 %, centres within 2 %.

    .venv/bin/python bench/colmap_dino.py [--data ../shared/data/middlebury_dinoSparseRing] [--rows all]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from strata.capture.capture import Capture
from strata.capture.colmap_cameras import CamerasConfig, compare_cameras, estimate_cameras
from strata.capture.formats.middlebury import read_middlebury
from strata.capture.hull import HullConfig, visual_hull
from strata.capture.segment import threshold_recipe
from strata.eval.silhouette import reprojection_iou

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "middlebury_dinoSparseRing"
TUNED = {"camera_model": "SIMPLE_PINHOLE", "shared_intrinsics": True, "turntable": True}
# Each row changes the tuned configuration (or the defaults) in one respect, to show what each choice buys.
ROWS: dict[str, dict] = {
    "defaults": {},
    "COLMAP-like (no guided, peak 0.0067, init 100/16°)": {"guided_matching": False, "peak_threshold": 0.0067,
                                                           "init_min_inliers": 100, "init_min_tri_angle": 16.0},
    "SIMPLE_PINHOLE, shared": {"camera_model": "SIMPLE_PINHOLE", "shared_intrinsics": True},
    "SIMPLE_PINHOLE, shared, no merge": {"camera_model": "SIMPLE_PINHOLE", "shared_intrinsics": True,
                                         "merge": False},
    "tuned (SIMPLE_PINHOLE, shared, turntable)": TUNED,
    "tuned, SIMPLE_RADIAL": {**TUNED, "camera_model": "SIMPLE_RADIAL"},
    "tuned, no guided matching": {**TUNED, "guided_matching": False},
    "tuned, --threshold 0.19": {**TUNED, "threshold": 0.19},
    "tuned, seed 2": {**TUNED, "seed": 2},
    "tuned, seed 3": {**TUNED, "seed": 3},
    "tuned, seed 4": {**TUNED, "seed": 4},
    "tuned, no turntable adjustment": {**TUNED, "turntable_adjust": False},
    "tuned, no turntable adjustment, seed 2": {**TUNED, "turntable_adjust": False, "seed": 2},
    "tuned, no turntable adjustment, seed 3": {**TUNED, "turntable_adjust": False, "seed": 3},
    "tuned, no turntable adjustment, seed 4": {**TUNED, "turntable_adjust": False, "seed": 4},
}


def hull_iou(capture: Capture) -> np.ndarray:
    """Reprojection IoU of the visual hull of the grey > 0.19 silhouettes of the capture's (undistorted) photos
    through its cameras, per view."""
    masks = [threshold_recipe(capture.image(i), 0.19) for i in range(len(capture))]
    hull = visual_hull(capture.cameras, masks, HullConfig(resolution=96))
    return reprojection_iou(hull.mesh.positions, hull.mesh.faces, capture.cameras, masks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--rows", default="all", help="comma-separated row numbers (from 1), or all")
    args = parser.parse_args()
    reference = read_middlebury(args.data)
    truth = {p.name: cam for p, cam in zip(reference.images, reference.cameras, strict=True)}
    ious = hull_iou(reference)
    print(f"Middlebury's cameras: hull IoU mean {ious.mean():.3f} / min {ious.min():.3f}\n")
    rows = list(ROWS.items()) if args.rows == "all" else [list(ROWS.items())[int(i) - 1] for i in args.rows.split(",")]
    print("| configuration | registered | focal error | centre error mean / max (% radius) | reprojection (px) "
          "| models | turntable (free px) | hull IoU mean / min | time |\n|---|---|---|---|---|---|---|---|---|")
    for name, change in rows:
        config = dataclasses.replace(CamerasConfig(), **change)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            try:
                result = estimate_cameras(args.data, Path(tmp), config)
            except Exception as exc:  # a configuration that fails is a row of the table too
                print(f"| {name} | 0/16 ({exc}) | | | | | | | {time.perf_counter() - start:.1f} s |")
                continue
            seconds = time.perf_counter() - start
            cams = result.capture.cameras
            c = compare_cameras(cams, [truth[cam.name.replace('.png', '') + '.png'] for cam in cams])
            turn = "" if result.free_error is None else \
                f"{'kept' if result.turntable else 'refused'} ({result.free_error:.3f})"
            iou = hull_iou(result.capture)
            print(f"| {name} | {len(cams)}/{result.total} | {100 * c.focal_error:+.1f} % | "
                  f"{100 * np.mean(c.centre_errors):.2f} / {100 * np.max(c.centre_errors):.2f} | "
                  f"{result.reprojection_error:.3f} | {' + '.join(map(str, result.models))} | {turn} | "
                  f"{iou.mean():.3f} / {iou.min():.3f} | {seconds:.1f} s |", flush=True)


if __name__ == "__main__":
    main()
