"""Benchmark: the live GPU visual hull (issue 16) — its agreement with the marching-intersections hull, and fps.

The synthetic turntable (:mod:`strata.synthetic.turntable`, ``--views`` views at ``--size``, exact masks) gives
the masks; the MI hull (``--resolution``) of the same masks is the reference. Printed: per input view (every
``--every``-th) the IoU of the GPU hull's silhouette with the MI mesh's rasterized one and with the mask, then
frames per second of :meth:`GpuVisualHull.render` (frame read back included) at ``--frame`` pixels from an
orbiting camera, with all views carving and with half of them, against the MI hull mesh drawn by the
``raster``-path rasterizer (:func:`strata.core.rasterize.rasterize`, the CPU) from the same cameras as a
baseline measured in the same run. On llvmpipe the GPU numbers are CPU work too.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from strata.capture.bbox import silhouette_bbox
from strata.capture.hull import HullConfig, visual_hull
from strata.core.camera import intrinsics, look_at
from strata.core.rasterize import rasterize
from strata.render.gpu.visual_hull import GpuVisualHull
from strata.synthetic.turntable import render_view, turntable_cameras


def _fps(draw, cameras, seconds: float) -> float:
    draw(cameras[0])
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        draw(cameras[frames % len(cameras)])
        frames += 1
    return frames / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=48)
    parser.add_argument("--size", default="320x240", help="input view size WxH")
    parser.add_argument("--resolution", type=int, default=256, help="MI hull resolution")
    parser.add_argument("--every", type=int, default=6)
    parser.add_argument("--frame", default="640x480", help="frame size WxH for the fps rows")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    fw, fh = (int(v) for v in args.frame.split("x"))
    cams = turntable_cameras(args.views, (w, h))
    masks = [render_view(c)[:, :, 3] >= 128 for c in cams]
    box = silhouette_bbox(cams, masks)
    mesh = visual_hull(cams, masks, HullConfig(resolution=args.resolution, bbox=box)).mesh
    gpu = GpuVisualHull(cams, masks, box)
    print(f"{args.views} views {w}×{h}, MI hull N={args.resolution} ({len(mesh.faces)} faces)")
    print(f"{'view':>5s} {'IoU vs MI':>10s} {'IoU vs mask':>12s}")
    for i in range(0, len(cams), args.every):
        sil = np.isfinite(gpu.render(cams[i]).depth)
        ref = rasterize(mesh.positions, mesh.faces, cams[i]).face >= 0
        print(f"{i:5d} {(sil & ref).sum() / (sil | ref).sum():10.4f} "
              f"{(sil & masks[i]).sum() / (sil | masks[i]).sum():12.4f}")
    centre = (box[0] + box[1]) / 2
    radius = float(np.linalg.norm(box[1] - box[0])) / 2 / math.sin(math.radians(20))
    orbit = [look_at(centre + radius * np.array([math.cos(a), math.sin(a), 0.5]), centre, np.array([0.0, 0.0, 1.0]),
                     intrinsics(0.5 * fh / math.tan(math.radians(20)), fw, fh), fw, fh)
             for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    half = np.arange(len(cams)) % 2 == 0
    base = _fps(lambda c: rasterize(mesh.positions, mesh.faces, c), orbit, args.seconds)
    rows = [("MI mesh, CPU rasterizer (baseline)", base),
            (f"GPU hull, {len(cams)} views carving", _fps(lambda c: gpu.render(c), orbit, args.seconds)),
            (f"GPU hull, {int(half.sum())} views carving", _fps(lambda c: gpu.render(c, half), orbit, args.seconds))]
    gpu.release()
    print(f"\n{'drawn at ' + args.frame:40s} {'fps':>8s} {'÷ baseline':>11s}")
    for name, fps in rows:
        print(f"{name:40s} {fps:8.2f} {fps / base:11.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
