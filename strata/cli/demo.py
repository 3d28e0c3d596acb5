"""``strata demo -o DIR``: the pipeline so far on a capture it makes itself (no data needed).

1. renders a synthetic turntable capture of a procedural object with a tunnel (exact masks, known cameras);
2. computes its visual hull by marching intersections and, as the baseline, by voxel carving;
3. decimates the hull, writes it as PLY, and measures it: reprojected silhouette IoU in every view, volume
   against the true object's, agreement of the two hull methods;
4. writes a picture: input views, their masks, and the hull shaded from the same cameras.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import trimesh
from tqdm import tqdm

from strata.capture.formats.native import read_native
from strata.capture.hull import HullConfig, visual_hull
from strata.capture.images import write_png
from strata.capture.synthetic import write_synthetic_capture
from strata.errors import InputError, atomic_path
from strata.eval.silhouette import reprojection_iou
from strata.eval.volume import volume_iou
from strata.export.mesh import write_mesh
from strata.model.simplify import decimate
from strata.render.preview import contact_sheet, shade


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the pipeline on a synthetic capture it makes itself",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("-o", "--output", metavar="DIR", type=Path, default=Path("demo_out"),
                        help="folder for the capture, the hull and the pictures (replaced if it exists)")
    parser.add_argument("--views", type=int, default=32, help="number of synthetic views")
    parser.add_argument("--resolution", "-n", type=int, default=192, help="hull resolution (rays per axis)")
    parser.add_argument("--faces", type=int, default=8000, help="faces of the decimated hull")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.views < 4:
        raise InputError("--views", "views", "need at least 4 views")
    out: Path = args.output
    if out.exists() and not (out / "demo.json").is_file():
        raise InputError(out, "-o", "exists and is not a demo output folder; refusing to replace it")
    with atomic_path(out) as tmp:
        tmp.mkdir()
        report = _run(tmp, args)
    print(f"demo: wrote {out}/ (capture/, hull.ply, hull.png, demo.json)")
    for line in report:
        print("  " + line)
    return 0


def _run(out: Path, args: argparse.Namespace) -> list[str]:
    t0 = time.perf_counter()
    with tqdm(total=args.views, desc="rendering synthetic capture", unit="view", leave=False, disable=None) as bar:
        write_synthetic_capture(out / "capture", views=args.views, progress=bar.update)
    capture = read_native(out / "capture")
    masks = capture.all_masks()
    seconds_capture = time.perf_counter() - t0
    # The first call of each numba kernel compiles it (cached on disk afterwards): do that on a tiny hull so
    # the timings below compare the methods, not the compiler.
    t0 = time.perf_counter()
    for method in ("mi", "voxel"):
        tiny = visual_hull(capture.cameras[:4], masks[:4], HullConfig(resolution=16, method=method))
    decimate(tiny.vertices, tiny.faces, len(tiny.faces) // 2)
    seconds_compile = time.perf_counter() - t0
    results = {}
    for method in ("mi", "voxel"):
        with tqdm(total=len(capture), desc=f"hull ({method})", unit="view", leave=False, disable=None) as bar:
            results[method] = visual_hull(capture.cameras, masks, HullConfig(resolution=args.resolution,
                                                                             method=method), bar.update)
    mi = results["mi"]
    vertices, faces = decimate(mi.vertices, mi.faces, args.faces)
    write_mesh(out / "hull.ply", vertices, faces)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    ious = reprojection_iou(vertices, faces, capture.cameras, masks)
    agreement = volume_iou(mi.vertices, mi.faces, results["voxel"].vertices, results["voxel"].faces)
    shown = list(range(0, len(capture), max(1, len(capture) // 4)))[:4]
    tiles = [capture.image(i)[:, :, :3] for i in shown] + [masks[i] for i in shown] + \
        [shade(vertices, faces, capture.cameras[i]) for i in shown]
    write_png(out / "hull.png", contact_sheet(tiles, cols=len(shown)))
    summary = {
        "views": len(capture),
        "resolution": args.resolution,
        "capture_seconds": seconds_capture,
        "compile_seconds": seconds_compile,
        "mi": {"seconds": mi.seconds, "faces_full": len(mi.faces), "interpolated_vertices": mi.interpolated_vertices},
        "voxel": {"seconds": results["voxel"].seconds, "faces_full": len(results["voxel"].faces)},
        "hull_faces": len(faces),
        "watertight": bool(mesh.is_watertight),
        "volume": float(mesh.volume),
        "reprojection_iou_mean": float(ious.mean()),
        "reprojection_iou_min": float(ious.min()),
        "mi_voxel_volume_iou": agreement,
    }
    (out / "demo.json").write_text(json.dumps(summary, indent=1))
    mi_time, vox_time = sum(mi.seconds.values()), sum(results["voxel"].seconds.values())
    return [
        f"synthetic capture: {len(capture)} views {capture.cameras[0].width}×{capture.cameras[0].height} "
        f"with exact masks ({seconds_capture:.1f} s); numba kernels ready in {seconds_compile:.1f} s",
        f"marching intersections N={args.resolution}: {mi_time:.2f} s, {len(mi.faces)} faces; "
        f"voxel carving: {vox_time:.2f} s; volume IoU of the two: {agreement:.4f}",
        f"hull.ply: {len(faces)} faces, watertight {'yes' if mesh.is_watertight else 'no'}, "
        f"volume {mesh.volume:.4f}",
        f"silhouette IoU of the hull in the {len(capture)} input views: mean {ious.mean():.4f}, "
        f"worst {ious.min():.4f} (view {capture.cameras[int(ious.argmin())].name})",
    ]
