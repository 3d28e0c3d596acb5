"""Benchmark: displacement mapping on the GPU against rasterizing the scan it was baked from.

The 35k-vertex Stanford bunny (``bun_zipper.ply``) is baked onto a base decimated to about 948 faces
(:func:`strata.model.simplify.decimate`, a 512² map). Every technique draws it at 640×480 from 4 cameras
around it on one moderngl context; the **baseline**, timed in the same run, rasterizes the 35k scan itself
with :class:`~strata.render.gpu.GpuRenderer` and a plain material (ambient only). Rows:

* ``raster`` — the scan (the baseline: ratio 1.0, and the reference image of every view);
* ``bump`` — the base mesh with its normal map (:class:`~strata.render.gpu.displacement_parallax.GpuParallax`, 0 steps);
* ``POM 16`` — parallax occlusion mapping on the base, 16 steps (the base's silhouette and depth);
* ``tetra full 32``, ``tetra tight 32``, ``tetra tight+var`` — the tetrahedral ray caster
  (:class:`~strata.render.gpu.displacement_raycast.GpuDisplacement`): [−s, s] volumes with N = 32, tight volumes with
  N = 32, tight volumes with the variable rate (one sample per texel);
* ``+ early z``, ``+ sort``, ``+ early z + sort``, ``+ silhouette``, ``+ sil. + early z`` — tight+var with the
  §5.4 options of :class:`~strata.render.displacement_raycast.RaycastOptions`: the prism-bottom depth pre-pass
  (``early_z``), front-to-back tetrahedra (``sort``), and the march only near the silhouette with bump mapping
  elsewhere (``silhouette_only``, threshold 0.3).

Each row's frames are whole render calls (draw, ``ctx.finish()``, read-back of depth and uv, and for the ray
caster its per-frame CPU set-up), cycling through the 4 views: at least ``--min-frames`` frames (and one per
view) and ``--seconds`` per row, after one untimed warm-up frame per view. Reported: fps, fps ÷ raster fps,
silhouette IoU against the scan's raster and mean |depth error| over the pixels both cover as % of the bounding
box diagonal, both averaged over the views. On llvmpipe (Mesa's CPU rasterizer) the numbers measure the
shaders' work on the CPU; on a GPU they measure the GPU.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import bake_displacement
from strata.model.simplify import decimate
from strata.render.displacement_volume import RaycastOptions
from strata.render.gpu import GpuRenderer
from strata.render.gpu.context import create_context
from strata.render.gpu.displacement_parallax import GpuParallax
from strata.render.gpu.displacement_raycast import GpuDisplacement
from strata.render.scene import Material, Scene, SceneObject

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "stanford_bunny"


def _fps(ctx, draw: Callable[[Camera], np.ndarray], cams: list[Camera], seconds: float, min_frames: int) -> float:
    for cam in cams:  # warm-up: uploads and caches
        draw(cam)
    ctx.finish()
    frames, start = 0, time.perf_counter()
    while frames < max(min_frames, len(cams)) or time.perf_counter() - start < seconds:
        draw(cams[frames % len(cams)])
        ctx.finish()
        frames += 1
    return frames / (time.perf_counter() - start)


def _errors(depths: list[np.ndarray], truth: list[np.ndarray], diag: float) -> tuple[float, float]:
    ious, errs = [], []
    for depth, ref in zip(depths, truth, strict=True):
        a, b = np.isfinite(depth), np.isfinite(ref)
        ious.append((a & b).sum() / max((a | b).sum(), 1))
        both = a & b
        errs.append(np.abs(depth[both] - ref[both]).mean() / diag * 100 if both.any() else np.nan)
    return float(np.mean(ious)), float(np.mean(errs))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--faces", type=int, default=948)
    parser.add_argument("--texture", type=int, default=512)
    parser.add_argument("--seconds", type=float, default=1.0, help="minimum drawing time per row")
    parser.add_argument("--min-frames", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "out" / "displace.json")
    args = parser.parse_args()
    scan_path = args.data / "bun_zipper.ply"
    if not scan_path.is_file():
        print(f"skipped: the Stanford bunny scan is not at {scan_path} (pass --data DIR holding bun_zipper.ply)")
        return

    scan = trimesh.load(scan_path, process=False)
    high = TriangleMesh(scan.vertices, scan.faces).validated("bun_zipper.ply")
    lo, hi = high.bounds()
    centre, diag = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    t0 = time.perf_counter()
    v, f = decimate(high.positions, high.faces, args.faces)
    dmap = bake_displacement(high, TriangleMesh(v, f).validated("base"), args.texture)
    print(f"base {len(dmap.base.faces)} faces, {args.texture}² map, baked in {time.perf_counter() - t0:.1f} s")
    w, h = 640, 480
    cams = [look_at(centre + 1.6 * diag * np.array([np.cos(a), 0.35, np.sin(a)]), centre, [0, 1, 0],
                    intrinsics(0.9 * h, w, h), w, h)
            for a in np.linspace(0, 2 * np.pi, 4, endpoint=False)]

    ctx = create_context()
    raster = GpuRenderer(ctx)
    parallax = GpuParallax(ctx)
    tetra = GpuDisplacement(ctx)
    scene = Scene((SceneObject(high, material=Material(ambient=1.0, diffuse=0.0)),))
    techniques: list[tuple[str, Callable[[Camera], np.ndarray]]] = [
        ("raster", lambda cam: raster.render(scene, cam, "single").depth),
        ("bump", lambda cam: parallax.render(dmap, cam, steps=0).depth),
        ("POM 16", lambda cam: parallax.render(dmap, cam, steps=16).depth),
        ("tetra full 32", lambda cam: tetra.render(dmap, cam, RaycastOptions(samples=32)).depth),
        ("tetra tight 32", lambda cam: tetra.render(dmap, cam, RaycastOptions(samples=32, tight=True)).depth),
        ("tetra tight+var", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True)).depth),
        ("+ early z", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True,
                                                                          early_z=True)).depth),
        ("+ sort", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True, sort=True)).depth),
        ("+ early z + sort", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True,
                                                                                 early_z=True, sort=True)).depth),
        ("+ silhouette", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True,
                                                                             silhouette_only=True)).depth),
        ("+ sil. + early z", lambda cam: tetra.render(dmap, cam, RaycastOptions(tight=True, variable=True,
                                                                                 silhouette_only=True,
                                                                                 early_z=True)).depth),
    ]
    renderer = f"{ctx.info['GL_RENDERER']} ({ctx.info['GL_VERSION']})"
    print(f"GL: {renderer}; CPU {platform.processor() or platform.machine()}; {w}×{h}, {len(cams)} views")
    print(f"{'technique':>16s} {'fps':>9s} {'÷ raster':>9s} {'IoU':>7s} {'depth err %':>12s}")
    rows: list[dict] = []
    with ctx:
        truth = [raster.render(scene, cam, "single").depth for cam in cams]
        baseline = None
        for name, draw in techniques:
            fps = _fps(ctx, draw, cams, args.seconds, args.min_frames)
            baseline = baseline or fps
            iou, err = _errors([draw(cam) for cam in cams], truth, diag)
            rows.append({"technique": name, "fps": fps, "ratio": fps / baseline, "iou": iou, "depth_error_pct": err})
            print(f"{name:>16s} {fps:9.2f} {fps / baseline:9.3f} {iou:7.4f} {err:12.3f}")
        tetra.release()
        parallax.release()
        raster.release()
    ctx.release()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"renderer": renderer, "size": [w, h], "faces": len(dmap.base.faces),
                                    "texture": args.texture, "rows": rows}, indent=1))
    print(f"wrote {args.out}")
    print("note: bench/README.md has no row for this bench yet; its owner may add one from the table above")


if __name__ == "__main__":
    main()
