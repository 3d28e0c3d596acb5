"""Displacement-mapped bunny against the rasterized scan: silhouette IoU and depth error from 8 views.

The 35k-vertex Stanford bunny is baked onto bases decimated to about 948 and 450 faces (512² maps). The
displaced surface is then ray cast by the CPU reference (:mod:`strata.render.displacement_raycast`: the thesis's
tetrahedra with tight volumes and variable sampling) from 8 cameras around it. Each image is compared with the
z-buffer of the scan itself: silhouette IoU, and mean |depth error| over the pixels both cover, as a
percentage of the bounding-box diagonal. "base" is the base mesh rasterized as it is. Bump mapping and
parallax occlusion mapping keep that silhouette, so its IoU is theirs.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh

from strata.core.camera import intrinsics, look_at
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize
from strata.model.displacement_bake import bake_displacement
from strata.model.simplify import decimate
from strata.render.displacement_raycast import raycast_displaced
from strata.render.displacement_volume import RaycastOptions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared" / "data" / "stanford_bunny")
    parser.add_argument("--faces", type=lambda t: [int(v) for v in t.split(",")], default=[948, 450])
    parser.add_argument("--texture", type=int, default=512)
    parser.add_argument("--size", type=int, default=320)
    args = parser.parse_args()
    scan = trimesh.load(args.data / "bun_zipper.ply", process=False)
    high = TriangleMesh(scan.vertices, scan.faces).validated("bun_zipper.ply")
    lo, hi = high.bounds()
    centre, diag = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cams = [look_at(centre + 1.6 * diag * np.array([np.cos(a), 0.35, np.sin(a)]), centre, [0, 1, 0],
                    intrinsics(0.9 * args.size, args.size, args.size), args.size, args.size)
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    truth = [rasterize(high.positions, high.faces, c) for c in cams]
    print(f"{'base':>10s} {'method':>12s} {'IoU mean':>9s} {'IoU min':>8s} {'depth err %':>12s} {'s/frame':>8s}")
    for target in args.faces:
        v, f = decimate(high.positions, high.faces, target)
        dmap = bake_displacement(high, TriangleMesh(v, f).validated("base"), args.texture)
        for name in ("base", "displaced"):
            ious, errs, secs = [], [], []
            for cam, ref in zip(cams, truth, strict=True):
                t0 = time.perf_counter()
                if name == "base":
                    depth = rasterize(dmap.base.positions, dmap.base.faces, cam).depth
                else:
                    depth = raycast_displaced(dmap, cam, options=RaycastOptions(tight=True, variable=True)).depth
                secs.append(time.perf_counter() - t0)
                a, b = np.isfinite(depth), ref.mask
                ious.append((a & b).sum() / (a | b).sum())
                both = a & b
                errs.append(np.abs(depth[both] - ref.depth[both]).mean() / diag * 100)
            print(f"{len(f):10d} {name:>12s} {np.mean(ious):9.4f} {np.min(ious):8.4f} {np.mean(errs):12.3f} "
                  f"{np.mean(secs):8.3f}")


if __name__ == "__main__":
    main()
