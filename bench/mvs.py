"""Multi-view stereo bounded by the hull (strata.model.plane_sweep + depth_fusion) against the hull alone.

Synthetic objects with exact shape (the demo turntable, :mod:`strata.synthetic.turntable`; a box with a bowl
pressed into its top, :func:`strata.synthetic.textured_object.dented_box_sdf`, wearing value noise): the mean
distance of the decimated mesh's surface to the true surface (|SDF| at 60k area-weighted samples) and of the
true surface to the mesh (60k samples against 300k of the mesh), both over what some camera can see (above
the turntable's floor: its cameras are all above it), and the first in the concavity alone (the turntable's
tunnel, the box's bowl). Then, when the NeRF-synthetic lego capture exists, the
held-out-view masked PSNR of the pipeline of ``strata eval views CAPTURE --holdout 20 --folds 1`` (DT 16/4/4)
with the stage off and on, both measured in this run. Time and peak memory per stage for each.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from strata.capture.formats import load_capture
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.eval.relight import folds
from strata.eval.views import methods_for, score_views, summarize
from strata.model.capture_model import CaptureConfig, capture_mesh, texture_views
from strata.model.depth_fusion import MVSConfig
from strata.model.plane_sweep import SweepConfig
from strata.synthetic import turntable
from strata.synthetic.textured_object import dented_box_sdf, ring_cameras, sdf_mesh, textured_views

LEGO = Path(__file__).resolve().parents[2] / "shared" / "data" / "nerf_synthetic_lego_train"


def samples(mesh: TriangleMesh, n: int, seed: int) -> np.ndarray:
    tm = trimesh.Trimesh(mesh.positions, mesh.faces, process=False)
    return np.asarray(trimesh.sample.sample_surface(tm, n, seed=seed)[0])


def distances(mesh: TriangleMesh, sdf, truth: np.ndarray, seen, concavity) -> tuple[float, float, float]:
    """(mean |sdf| over the mesh's seen samples, mean distance of the seen true samples to the mesh, mean |sdf|
    over the mesh's samples in the concavity)."""
    p = samples(mesh, 60000, 0)
    p = p[seen(p)]
    tree = cKDTree(samples(mesh, 300000, 1))
    return (float(np.abs(sdf(p)).mean()), float(tree.query(truth[seen(truth)])[0].mean()),
            float(np.abs(sdf(p[concavity(p)])).mean()))


def scenes(size_scale: float):
    def above_floor(p):
        return p[:, 2] > -turntable.BOX_HALF[2] + 0.01

    def everywhere(p):
        return np.ones(len(p), dtype=bool)

    def tunnel(p):
        return (np.hypot(p[:, 0], p[:, 2]) < turntable.TUNNEL_RADIUS + 0.02) & (np.abs(p[:, 1]) < 0.33)

    def bowl(p):
        return (np.hypot(p[:, 0], p[:, 1]) < 0.3) & (p[:, 2] > 0.0)

    w, h = round(320 * size_scale), round(240 * size_scale)
    cams = turntable.turntable_cameras(32, (w, h))
    truth = sdf_mesh(turntable.object_sdf, [-0.8, -0.6, -0.6], [0.8, 0.6, 1.0], 160)
    yield "turntable", cams, [turntable.render_view(c) for c in cams], turntable.object_sdf, truth, above_floor, tunnel
    cams = ring_cameras(24, (round(240 * size_scale),) * 2, (60.0, 30.0, -30.0))
    truth = sdf_mesh(dented_box_sdf, [-0.7, -0.7, -0.5], [0.7, 0.7, 0.5], 128)
    yield "dented box", cams, textured_views(truth, cams), dented_box_sdf, truth, everywhere, bowl


def stage_line(log: StageLog) -> str:
    """Each stage's seconds and peak MB, and what the stereo stages measured (coverage, kept, carved)."""
    def extra(e: dict) -> str:
        shown = [f"{k} {e[k]:.3f}" for k in ("coverage", "kept", "carved") if k in e]
        return f" ({', '.join(shown)})" if shown else ""

    return ", ".join(f"{k} {e['seconds']:.1f} s / {e['peak_mb']:.0f} MB{extra(e)}" for k, e in log.stages.items())


def synthetic(args) -> None:
    print(f"{'object':12s} {'mesh':8s} {'mesh→truth':>11s} {'truth→mesh':>11s} {'concavity':>10s}  "
          "stages (seconds / peak MB)")
    for name, cams, images, sdf, truth, seen, concavity in scenes(args.size):
        masks = [im[..., 3] >= 128 for im in images]
        truth_points = samples(truth, 60000, 2)
        rows = {}
        for label, mvs in (("hull", None), ("mvs", mvs_config(args))):
            log = StageLog()
            config = CaptureConfig(resolution=args.resolution, faces=args.faces, mvs=mvs)
            mesh = capture_mesh(cams, masks, config, log, photos=lambda i, images=images: images[i][..., :3])
            rows[label] = distances(mesh, sdf, truth_points, seen, concavity)
            a, b, c = rows[label]
            print(f"{name:12s} {label:8s} {a:11.4f} {b:11.4f} {c:10.4f}  {stage_line(log)}")
        print(f"{name:12s} {'ratio':8s} " + " ".join(f"{m / h:{w}.2f}" for m, h, w in
                                                      zip(rows["mvs"], rows["hull"], (11, 11, 10), strict=True)))


def mvs_config(args) -> MVSConfig:
    return MVSConfig(SweepConfig(depth=args.depth, scale=args.scale, slanted=not args.fronto), rounds=args.rounds)


def lego(path: Path, faces: int, mvs_on: MVSConfig) -> None:
    capture = load_capture(path)
    masks = capture.all_masks()
    held = folds(len(capture), 20)[0]
    train = np.setdiff1d(np.arange(len(capture)), held)
    cams, train_masks = [capture.cameras[i] for i in train], [masks[i] for i in train]

    def photo(j: int) -> np.ndarray:
        return capture.image(int(train[j]))[..., :3]

    print(f"\n{path.name}: {len(train)} views build, {len(held)} held out (the fold of --holdout 20 --folds 1)")
    print(f"  {'mesh':6s} {'DT 16/4/4 PSNR':>15s} {'SSIM':>7s} {'faces':>6s}  stages (seconds / peak MB)")
    for label, mvs in (("hull", None), ("mvs", mvs_on)):
        log = StageLog()
        start = time.perf_counter()
        config = CaptureConfig(faces=faces, mvs=mvs)
        mesh = capture_mesh(cams, train_masks, config, log, photos=photo)
        atlas, views, _, _ = texture_views(mesh, photo, train_masks, cams, config, log)
        methods = methods_for(views, atlas.mesh, ((16, 4, 4),))[:1]
        scores, _ = score_views(methods, [capture.cameras[i] for i in held], [capture.image(i) for i in held],
                                [masks[i] for i in held])
        row = summarize(scores)[0]
        print(f"  {label:6s} {row['psnr']:15.2f} {row['ssim']:7.4f} {len(mesh.faces):6d}  {stage_line(log)}; "
              f"all {time.perf_counter() - start:.0f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=CaptureConfig.resolution, help="hull rays per axis")
    parser.add_argument("--faces", type=int, default=CaptureConfig.faces)
    parser.add_argument("--size", type=float, default=1.0, help="scale of the synthetic views' sizes")
    parser.add_argument("--lego", type=Path, default=LEGO, help="the NeRF-synthetic lego capture (skipped if absent)")
    parser.add_argument("--depth", type=float, default=SweepConfig.depth,
                        help="sweep depth behind the hull, fraction of its box's diagonal")
    parser.add_argument("--scale", type=float, default=SweepConfig.scale, help="matching scale of the photos")
    parser.add_argument("--rounds", type=int, default=MVSConfig.rounds, help="sweeps and carvings")
    parser.add_argument("--fronto", action="store_true", help="fronto-parallel windows instead of slanted ones")
    parser.add_argument("--no-synthetic", action="store_true")
    parser.add_argument("--no-lego", action="store_true")
    args = parser.parse_args()
    if not args.no_synthetic:
        synthetic(args)
    if not args.no_lego:
        if args.lego.is_dir():
            lego(args.lego, args.faces, mvs_config(args))
        else:
            print(f"\n{args.lego} not found: no lego row")


if __name__ == "__main__":
    main()
