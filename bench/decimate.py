"""Decimation of visual hulls: Strata's manifold-keeping quadric collapse against fast-simplification.

For the demo object's hull (N=192) and, where ../shared/data is present, the dino (recipe masks) and lego
(alpha) hulls at N=256, each decimated to 2k, 10k and 50k faces: time, faces reached, watertightness, and
volume IoU against the full surface. fast-simplification (Fast-Quadric-Mesh-Simplification) is the
baseline; it is not a Strata dependency: `pip install fast-simplification` to include it.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from strata.capture.formats import load_capture
from strata.capture.hull import HullConfig, visual_hull
from strata.capture.segment import threshold_recipe
from strata.eval.volume import volume_iou
from strata.model.simplify import decimate
from strata.synthetic.turntable import write_synthetic_capture

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

try:
    import fast_simplification
except ImportError:  # the baseline is optional
    fast_simplification = None


def hulls(data: Path, tmp: Path):
    demo = load_capture(write_synthetic_capture(tmp / "demo"))
    yield "demo N=192", visual_hull(demo.cameras, demo.all_masks(), HullConfig(resolution=192))
    if (data / "middlebury_dinoSparseRing").is_dir():
        dino = load_capture(data / "middlebury_dinoSparseRing")
        masks = [threshold_recipe(dino.image(i)) for i in range(len(dino))]
        yield "dino N=256", visual_hull(dino.cameras, masks, HullConfig(resolution=256))
    if (data / "nerf_synthetic_lego_train").is_dir():
        lego = load_capture(data / "nerf_synthetic_lego_train")
        yield "lego N=256", visual_hull(lego.cameras, lego.all_masks(), HullConfig(resolution=256))


def row(name: str, v: np.ndarray, f: np.ndarray, seconds: float, full) -> str:
    mesh = trimesh.Trimesh(v, f, process=False)
    return (f"{name} {seconds:5.2f} s, {len(f):6d} faces, watertight {'yes' if mesh.is_watertight else 'no '}, "
            f"volume IoU {volume_iou(v, f, full.vertices, full.faces):.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--targets", default="2000,10000,50000")
    args = parser.parse_args()
    box = trimesh.creation.icosphere(2)
    decimate(box.vertices, box.faces, 100)  # compile outside the timing
    with tempfile.TemporaryDirectory() as tmp:
        for name, hull in hulls(args.data, Path(tmp)):
            print(f"{name}: {len(hull.mesh.faces)} faces")
            for target in (int(t) for t in args.targets.split(",")):
                t0 = time.perf_counter()
                v, f = decimate(hull.mesh.positions, hull.mesh.faces, target)
                ours = time.perf_counter() - t0
                print(f"  -> {target:6d}  strata {row('', v, f, ours, hull)}")
                if fast_simplification is not None:
                    t0 = time.perf_counter()
                    v2, f2 = fast_simplification.simplify(hull.mesh.positions, hull.mesh.faces,
                                                          target_reduction=1 - target / len(hull.mesh.faces))
                    fast = time.perf_counter() - t0
                    print(f"          fast   {row('', v2, f2, fast, hull)}   (time ratio {ours / fast:.1f}×)")


if __name__ == "__main__":
    main()
