"""Photo-consistency refinement of the visual hull (strata/model/photo_consistency.py) against the exact shape.

On the demo's synthetic turntable (strata/synthetic/turntable.py: the shape is a signed distance field, so the
distance of any surface point to the truth is |sdf|), it builds the hull the way ``strata capture`` does
(marching intersections, decimation), refines it, and prints for both the mean and 90th-percentile distance
to the true surface over area-weighted surface samples (as a fraction of the bounding-box diagonal too),
and the volume.

    .venv/bin/python bench/photo_consistency.py [--views 48 --size 320x240 --resolution 128 --faces 20000]

``--lego`` instead scores held-out views of ``nerf_synthetic_lego_train`` (80 views build, every 5th of the
100 held out, ``strata capture``'s defaults): masked PSNR / SSIM of the dynamic texture (default basis) and the
flat texture on the hull and on the refined hull (about 5 min).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from strata.core.profile import StageLog
from strata.model.capture_model import CaptureConfig, capture_mesh
from strata.model.photo_consistency import RefineConfig, refine_by_photo_consistency
from strata.synthetic.turntable import object_sdf, render_view, turntable_cameras


def surface_samples(positions: np.ndarray, faces: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    p = positions.astype(np.float64)
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(faces), count, p=area / area.sum())
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    return (1 - s)[:, None] * a[pick] + (s * (1 - r2))[:, None] * b[pick] + (s * r2)[:, None] * c[pick]


def volume(positions: np.ndarray, faces: np.ndarray) -> float:
    p = positions.astype(np.float64)
    return float(np.einsum("ij,ij->i", p[faces[:, 0]], np.cross(p[faces[:, 1]], p[faces[:, 2]])).sum() / 6)


def report(name: str, positions: np.ndarray, faces: np.ndarray, diagonal: float) -> dict:
    d = np.abs(object_sdf(surface_samples(positions, faces, 200_000)))
    row = {"mean": float(d.mean()), "p90": float(np.percentile(d, 90)), "volume": volume(positions, faces)}
    print(f"| {name} | {row['mean']:.4f} ({100 * row['mean'] / diagonal:.2f} %) | {row['p90']:.4f} | "
          f"{row['volume']:.4f} |")
    return row


def lego(args) -> None:
    import warnings
    from pathlib import Path

    from strata.capture.formats import load_capture
    from strata.eval.views import methods_for, score_views
    from strata.model.capture_model import basis_for, refine_mesh, texture_views

    warnings.simplefilter("ignore")
    cap = load_capture(Path(__file__).resolve().parents[2] / "shared" / "data" / "nerf_synthetic_lego_train")
    held = np.arange(0, len(cap), 5)
    train = np.setdiff1d(np.arange(len(cap)), held)
    cams = [cap.cameras[i] for i in train]
    masks = [cap.mask(int(i)) for i in train]

    def photo(j: int) -> np.ndarray:
        return cap.image(int(train[j]))[..., :3]

    hull = capture_mesh(cams, masks, CaptureConfig(), StageLog())
    print("| geometry | method | PSNR dB | SSIM | bytes |")
    print("|---|---|---|---|---|")
    for name, refine in (("visual hull", None), ("refined", RefineConfig(rounds=args.rounds))):
        start = time.time()
        config = CaptureConfig(refine=refine)
        mesh = refine_mesh(hull, photo, masks, cams, config, StageLog())
        atlas, views, _, _ = texture_views(mesh, photo, masks, cams, config, StageLog())
        methods = [m for m in methods_for(views, atlas.mesh, [basis_for(len(train))]) if m.name != "VDTM"]
        scores, _ = score_views(methods, [cap.cameras[i] for i in held], [cap.image(int(i)) for i in held],
                                [cap.mask(int(i)) for i in held])
        for method, sc in scores.items():
            print(f"| {name} | {method} | {np.mean(sc['psnr']):.2f} | {np.mean(sc['ssim']):.4f} | "
                  f"{sc['bytes'][0]} |", flush=True)
        print(f"({name}: {time.time() - start:.0f} s, {atlas.summary()})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=48)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--faces", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=RefineConfig.rounds)
    parser.add_argument("--smoothness", type=float, default=RefineConfig.smoothness)
    parser.add_argument("--depth", type=float, default=RefineConfig.depth)
    parser.add_argument("--no-masks", action="store_true", help="without the silhouettes' constraints (rims, "
                        "the hull's middle)")
    parser.add_argument("--lego", action="store_true", help="held-out views of lego instead (80/20)")
    args = parser.parse_args()
    if args.lego:
        lego(args)
        return
    width, height = (int(v) for v in args.size.split("x"))
    cameras = turntable_cameras(args.views, (width, height))
    start = time.time()
    shots = [render_view(c) for c in cameras]
    print(f"rendered {len(cameras)} views {width}×{height} in {time.time() - start:.1f} s")
    masks = [s[..., 3] > 0 for s in shots]
    mesh = capture_mesh(cameras, masks, CaptureConfig(resolution=args.resolution, faces=args.faces), StageLog())
    lo, hi = mesh.bounds()
    diagonal = float(np.linalg.norm(hi - lo))
    start = time.time()
    config = RefineConfig(rounds=args.rounds, smoothness=args.smoothness, depth=args.depth)
    refined = refine_by_photo_consistency(mesh, lambda i: shots[i][..., :3], cameras, config,
                                          None if args.no_masks else masks)
    seconds = time.time() - start
    print(f"refined {len(mesh.positions)} vertices in {seconds:.1f} s ({args.rounds} rounds); "
          f"{100 * refined.scored:.0f} % scored in the last round, mean offset {refined.offset.mean():.4f}, "
          f"max {refined.offset.max():.4f}")
    print("| surface | mean distance to the truth (of the diagonal) | 90th percentile | volume |")
    print("|---|---|---|---|")
    report("visual hull", mesh.positions, mesh.faces, diagonal)
    report("refined", refined.mesh.positions, refined.mesh.faces, diagonal)


if __name__ == "__main__":
    main()
