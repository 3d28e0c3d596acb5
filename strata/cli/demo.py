"""``strata demo -o DIR``: the pipeline so far on a capture it makes itself (no data needed).

1. renders a synthetic turntable capture of a glossy procedural object with a tunnel (exact masks, known
   cameras; the highlight moves from view to view);
2. computes its visual hull by marching intersections and, as the baseline, by voxel carving;
3. decimates the hull, writes it as PLY, and measures it: reprojected silhouette IoU in every view, volume
   against the true object's, agreement of the two hull methods;
4. writes a picture: input views, their masks, and the hull shaded from the same cameras;
5. runs the whole capture system (:mod:`strata.model.capture_model`) on all views but every eighth:
   hull, atlas, occlusion-aware warping and a view-dependent dynamic texture (captured.glb); it renders the
   held-out views with it, the flat texture and VDTM, and scores them against the photos (novel_views.png,
   views_eval.json);
6. factors synthetic point tracks with known truth (noise, outliers, missing entries) by orthographic
   structure from motion and reports the structure error;
7. fits a view-dependent dynamic texture to a procedural glossy sphere (model.glb), places it and the
   captured model beside the Phong-lit hull on a textured floor (scene.json), and renders the scene with the
   CPU reference and, where OpenGL is available, the GPU ``single`` technique (scene.png), reporting how far
   the two agree.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from strata.capture.factorization import factorize
from strata.capture.formats.native import read_native
from strata.capture.hull import HullConfig, visual_hull
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, plan
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path
from strata.eval.relight import psnr
from strata.eval.silhouette import reprojection_iou
from strata.eval.structure import structure_error
from strata.eval.views import methods_for, score_views, summarize
from strata.eval.volume import volume_iou
from strata.exchange.mesh_file import write_mesh
from strata.exchange.model_file import write_model_glb
from strata.exchange.scene_file import load_scene
from strata.model.capture_model import CaptureConfig, build_capture_model
from strata.model.simplify import decimate
from strata.render.frame_renderer import FrameRenderer
from strata.render.preview import contact_sheet, shade
from strata.render.scene import framing_camera
from strata.synthetic.glossy import GlossyModel
from strata.synthetic.tracks import synthetic_tracks
from strata.synthetic.turntable import write_synthetic_capture


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the pipeline on a synthetic capture it makes itself",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("-o", "--output", metavar="DIR", type=Path, default=Path("demo_out"),
                        help="new (or empty) folder for the capture, the hull and the pictures; --overwrite "
                             "replaces an earlier demo's")
    add_overwrite_option(parser)
    parser.add_argument("--views", type=int, default=48, help="number of synthetic views")
    parser.add_argument("--resolution", "-n", type=int, default=192, help="hull resolution (rays per axis)")
    parser.add_argument("--faces", type=int, default=8000, help="faces of the decimated hull")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.views < 4:
        raise InputError("--views", "views", "need at least 4 views")
    out: Path = args.output
    plan(args, [Output(out, FOLDER)])
    with atomic_path(out) as tmp:
        tmp.mkdir()
        report = _run(tmp, args)
    print(f"demo: wrote {out}/ (capture/, hull.ply, hull.png, captured.glb, novel_views.png, views_eval.json, "
          "model.glb, scene.json, scene.png, demo.json)")
    for line in report:
        print("  " + line)
    return 0


def _run(out: Path, args: argparse.Namespace) -> list[str]:
    t0 = time.perf_counter()
    with tqdm(total=args.views, desc="rendering synthetic capture", unit="view", leave=False, disable=None) as bar:
        write_synthetic_capture(out / "capture", views=args.views, progress=bar.update, gloss=0.6)
    capture = read_native(out / "capture")
    masks = capture.all_masks()
    seconds_capture = time.perf_counter() - t0
    # The first call of each numba kernel compiles it (cached on disk afterwards): do that on a tiny hull so
    # the timings below compare the methods, not the compiler.
    t0 = time.perf_counter()
    for method in ("mi", "voxel"):
        tiny = visual_hull(capture.cameras[:4], masks[:4], HullConfig(resolution=16, method=method))
    decimate(tiny.mesh.positions, tiny.mesh.faces, len(tiny.mesh.faces) // 2)
    seconds_compile = time.perf_counter() - t0
    results = {}
    for method in ("mi", "voxel"):
        with tqdm(total=len(capture), desc=f"hull ({method})", unit="view", leave=False, disable=None) as bar:
            results[method] = visual_hull(capture.cameras, masks, HullConfig(resolution=args.resolution,
                                                                             method=method), bar.update)
    mi = results["mi"]
    vertices, faces = decimate(mi.mesh.positions, mi.mesh.faces, args.faces)
    write_mesh(out / "hull.ply", vertices, faces)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    ious = reprojection_iou(vertices, faces, capture.cameras, masks)
    voxel = results["voxel"].mesh
    agreement = volume_iou(mi.mesh.positions, mi.mesh.faces, voxel.positions, voxel.faces)
    shown = list(range(0, len(capture), max(1, len(capture) // 4)))[:4]
    tiles = [capture.image(i)[:, :, :3] for i in shown] + [masks[i] for i in shown] + \
        [shade(vertices, faces, capture.cameras[i]) for i in shown]
    write_png(out / "hull.png", contact_sheet(tiles, cols=len(shown)))
    summary = {
        "views": len(capture),
        "resolution": args.resolution,
        "capture_seconds": seconds_capture,
        "compile_seconds": seconds_compile,
        "mi": {"seconds": mi.seconds, "faces_full": len(mi.mesh.faces),
               "interpolated_vertices": mi.interpolated_vertices},
        "voxel": {"seconds": results["voxel"].seconds, "faces_full": len(voxel.faces)},
        "hull_faces": len(faces),
        "watertight": bool(mesh.is_watertight),
        "volume": float(mesh.volume),
        "reprojection_iou_mean": float(ious.mean()),
        "reprojection_iou_min": float(ious.min()),
        "mi_voxel_volume_iou": agreement,
    }
    capture_lines = _capture_model(out, capture, masks, args, summary)
    sfm_line = _structure_from_motion(summary)
    render_lines = _render_scene(out, vertices, summary)
    (out / "demo.json").write_text(json.dumps(summary, indent=1))
    mi_time, vox_time = sum(mi.seconds.values()), sum(results["voxel"].seconds.values())
    return [
        f"synthetic capture: {len(capture)} views {capture.cameras[0].width}×{capture.cameras[0].height} "
        f"with exact masks ({seconds_capture:.1f} s); numba kernels ready in {seconds_compile:.1f} s",
        f"marching intersections N={args.resolution}: {mi_time:.2f} s, {len(mi.mesh.faces)} faces; "
        f"voxel carving: {vox_time:.2f} s; volume IoU of the two: {agreement:.4f}",
        f"hull.ply: {len(faces)} faces, watertight {'yes' if mesh.is_watertight else 'no'}, "
        f"volume {mesh.volume:.4f}",
        f"silhouette IoU of the hull in the {len(capture)} input views: mean {ious.mean():.4f}, "
        f"worst {ious.min():.4f} (view {capture.cameras[int(ious.argmin())].name})",
        *capture_lines,
        sfm_line,
        *render_lines,
    ]


def _structure_from_motion(summary: dict) -> str:
    """Factorization of synthetic tracks (the camera model chosen automatically): 30 frames × 100 points,
    σ = 0.5 px, 5 % gross outlier points, 20 % of the entries missing."""
    made = synthetic_tracks(seed=1, noise=0.5, outliers=0.05, missing=0.2)
    result = factorize(made.tracks)
    error = structure_error(result, made.points, ~made.outliers)
    dropped = int((~result.inliers & made.outliers).sum())
    summary["sfm"] = {"model": result.model, "structure_error": error, "residual_rms_px": result.residual_rms,
                      "outlier_tracks_dropped": dropped, "outlier_entries": result.outlier_entries,
                      "outliers": int(made.outliers.sum())}
    return (f"{result.model} SfM (chosen by BIC) of {made.tracks.frames}×{made.tracks.points} synthetic tracks "
            f"(σ 0.5 px, 20 % missing): structure error {100 * error:.2f} % of the size, residual "
            f"{result.residual_rms:.2f} px; of {int(made.outliers.sum())} gross outlier tracks {dropped} dropped, "
            f"{result.outlier_entries} spoilt entries set aside")


def _capture_model(out: Path, capture, masks: list[np.ndarray], args: argparse.Namespace, summary: dict
                   ) -> list[str]:
    """The capture system on 7 of every 8 views; the eighth are novel views to score DT, flat and VDTM on."""
    held = np.arange(0, len(capture), 8)
    train = np.setdiff1d(np.arange(len(capture)), held)
    config = CaptureConfig(resolution=args.resolution, faces=args.faces, texture=512)
    with tqdm(total=2 * len(train), desc="capture system", unit="step", leave=False, disable=None) as bar:
        result = build_capture_model(lambda j: capture.image(int(train[j]))[..., :3], [masks[i] for i in train],
                                     [capture.cameras[i] for i in train], config, lambda stage, n, total: bar.update(n))
    write_model_glb(out / "captured.glb", result.model, result.orientation)  # stands up in glTF viewers
    methods = methods_for(result.views, result.model.mesh, model=result.model)
    scores, tiles = score_views(methods, [capture.cameras[i] for i in held], [capture.image(i) for i in held],
                                [masks[i] for i in held], keep=3)
    rows = summarize(scores)
    (out / "views_eval.json").write_text(json.dumps(rows, indent=1))
    write_png(out / "novel_views.png", contact_sheet([t for row in tiles for t in row], cols=len(tiles[0])))
    summary["capture_system"] = {"stages": result.log.stages, "atlas": result.atlas.summary(), "held_out": rows}
    seconds = sum(s["seconds"] for s in result.log.stages.values())
    table = ", ".join(f"{r['method']} {r['psnr']:.2f} dB ({r['bytes'] / 1e3:.0f} kB)" for r in rows)
    return [f"capture system on {len(train)} views ({seconds:.1f} s): {result.atlas.summary()}",
            f"{len(held)} novel views (photo | DT | flat | VDTM in novel_views.png): {table}"]


def _render_scene(out: Path, hull_vertices: np.ndarray, summary: dict) -> list[str]:
    """The glossy sphere, the captured model, the Phong-lit hull and a floor in one scene, drawn by the CPU
    and (if it can) the GPU."""
    t0 = time.perf_counter()
    write_model_glb(out / "model.glb", GlossyModel().build().stored())
    seconds_model = time.perf_counter() - t0
    lo, hi = hull_vertices.min(axis=0), hull_vertices.max(axis=0)
    size = float((hi - lo).max())
    checker = ((np.add.outer(np.arange(8), np.arange(8)) % 2) * 120 + 80).astype(np.uint8)
    write_png(out / "floor.png", np.repeat(np.repeat(checker, 16, 0), 16, 1))
    (out / "floor.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                                   "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    centre = (lo + hi) / 2
    scene = {"objects": [
        {"mesh": "hull.ply", "material": {"colour": [0.7, 0.55, 0.4], "specular": 0.3, "shininess": 24}},
        {"model": "model.glb", "scale": 0.3 * size, "translate": (centre + np.array([0.85 * size, 0, 0])).tolist()},
        {"model": "captured.glb", "translate": [0.0, 1.1 * size, 0.0]},
        {"mesh": "floor.obj", "scale": 1.3 * size,
         "translate": [centre[0] + 0.4 * size, centre[1] + 0.55 * size, float(lo[2])],
         "material": {"texture": "floor.png", "ambient": 0.3, "diffuse": 0.7}}],
        "lights": [{"direction": [0.4, -0.45, 0.8]}], "background": [0.02, 0.02, 0.03], "up": [0, 0, 1]}
    (out / "scene.json").write_text(json.dumps(scene, indent=1))
    loaded = load_scene(out / "scene.json")
    camera = framing_camera(loaded, 480, 320, direction=(0.3, -1.0, 0.55))
    t0 = time.perf_counter()
    cpu = linear_to_srgb8(FrameRenderer("software").render(loaded, camera).colour)
    seconds_cpu = time.perf_counter() - t0
    tiles, line = [cpu], "GPU: not available here"
    try:
        gpu = FrameRenderer("single")
        t0 = time.perf_counter()
        frame = gpu.render(loaded, camera)
        seconds_gpu = time.perf_counter() - t0
        gpu.release()
        agreement = psnr(linear_to_srgb8(frame.colour), cpu, np.ones(cpu.shape[:2], bool))
        tiles.append(linear_to_srgb8(frame.colour))
        summary["render"] = {"software_seconds": seconds_cpu, "single_seconds": seconds_gpu,
                             "single_vs_software_psnr": agreement}
        line = f"GPU single technique agrees with the CPU reference at {agreement:.1f} dB PSNR"
    except Exception as exc:  # no OpenGL context on this machine: the CPU render stands alone
        line = f"GPU: not available here ({type(exc).__name__}: {exc})"
        summary["render"] = {"software_seconds": seconds_cpu, "gpu": line}
    write_png(out / "scene.png", contact_sheet(tiles, cols=len(tiles)))
    return [f"model.glb: glossy sphere, view-dependent dynamic texture fitted in {seconds_model:.1f} s; "
            f"scene.png: it, the captured model and the hull on a textured floor, CPU reference {seconds_cpu:.2f} s",
            line]
