"""The ceiling the geometry puts on a capture of the demo turntable: its true shape against the surfaces the
capture system makes, textured and scored alike on held-out views.

The demo object (:mod:`strata.synthetic.turntable`, a box with a tunnel and a sphere, glossy as ``strata demo``
renders it) is written into a temporary folder; ``--holdout`` views spread over the turntable are held out
(the first fold of ``strata eval views --holdout``). Three surfaces of ``strata capture``'s ``--faces``, each
textured from the build views by the capture's own stages (``texture_views``) and drawn from the held-out
cameras:

* the visual hull, decimated (``--no-mvs --offset 0``);
* the default: carved by multi-view stereo and offset to the silhouettes;
* the true shape: marching cubes of the object's signed distance on a ``--truth`` grid, decimated alike.

For each it prints the distances of ``bench/mvs.py`` (mesh → truth and truth → mesh above the floor, mesh →
truth in the tunnel; world units, the object is 1.2 wide) and the masked PSNR of DT (automatic basis), flat
texturing and VDTM; then the true shape's gain over the others. Everything is measured in this run.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np
from mvs import distances, samples

from strata.capture.formats import load_capture
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.eval.relight import folds
from strata.eval.views import AUTO, methods_for, score_views, summarize
from strata.model.capture_model import CaptureConfig, decimated_hull, refined_surfaces, texture_views
from strata.model.depth_fusion import MVSConfig
from strata.model.simplify import decimate
from strata.synthetic import turntable
from strata.synthetic.textured_object import sdf_mesh

TRUTH_BOX = (np.array([-0.8, -0.6, -0.6]), np.array([0.8, 0.6, 1.0]))


def above_floor(p: np.ndarray) -> np.ndarray:
    return p[:, 2] > -turntable.BOX_HALF[2] + 0.01


def in_tunnel(p: np.ndarray) -> np.ndarray:
    return (np.hypot(p[:, 0], p[:, 2]) < turntable.TUNNEL_RADIUS + 0.02) & (np.abs(p[:, 1]) < 0.33)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=48, help="views of the turntable (the demo's 48)")
    parser.add_argument("--gloss", type=float, default=0.6, help="specular strength (the demo's 0.6)")
    parser.add_argument("--holdout", type=int, default=8, help="views held out, spread over the turntable")
    parser.add_argument("--truth", type=int, default=320, help="grid of the true shape's marching cubes")
    args = parser.parse_args()
    config = dataclasses.replace(CaptureConfig(), mvs=MVSConfig())  # strata capture's defaults
    with tempfile.TemporaryDirectory() as tmp:
        capture = load_capture(turntable.write_synthetic_capture(Path(tmp) / "capture", args.views, gloss=args.gloss))
        held = folds(len(capture), args.holdout)[0]
        train = np.setdiff1d(np.arange(len(capture)), held)
        masks = capture.all_masks()
        cams, build_masks = [capture.cameras[i] for i in train], [masks[i] for i in train]

        def photo(j: int) -> np.ndarray:
            return capture.image(int(train[j]))[..., :3]

        hull, full = decimated_hull(cams, build_masks, config, StageLog())
        default, _ = refined_surfaces(hull, full, cams, build_masks, config, StageLog(), photos=photo)
        truth_full = sdf_mesh(turntable.object_sdf, *TRUTH_BOX, args.truth)
        truth = TriangleMesh(*decimate(truth_full.positions, truth_full.faces, len(hull.faces)))
        truth_points = samples(truth_full, 60000, 2)
        print(f"demo turntable, {len(train)} build views / {len(held)} held out ({capture.cameras[0].width}×"
              f"{capture.cameras[0].height}, gloss {args.gloss}), {config.faces} faces\n")
        print(f"| surface | faces | mesh → truth | truth → mesh | tunnel | {AUTO} DT | flat | VDTM |")
        print("|---|---|---|---|---|---|---|---|")
        scored = {}
        for name, mesh in (("visual hull", hull), ("carved and offset (default)", default), ("true shape", truth)):
            near, far, tunnel = distances(mesh, turntable.object_sdf, truth_points, above_floor, in_tunnel)
            atlas, views, _, _ = texture_views(mesh, photo, build_masks, cams, config, StageLog())
            scores, _ = score_views(methods_for(views, atlas.mesh, (AUTO,)), [capture.cameras[i] for i in held],
                                    [capture.image(int(i)) for i in held], [masks[i] for i in held])
            rows = summarize(scores)
            scored[name] = rows[0]["psnr"]
            cells = " | ".join(f"{r['psnr']:.2f}" + (f" ({r['method'].split()[-1]})" if r is rows[0] else "")
                               for r in rows)
            print(f"| {name} | {len(mesh.faces)} | {near:.4f} | {far:.4f} | {tunnel:.4f} | {cells} |", flush=True)
    print(f"\nthe true shape's DT against the hull's: {scored['true shape'] - scored['visual hull']:+.2f} dB, "
          f"against the default's: {scored['true shape'] - scored['carved and offset (default)']:+.2f} dB")


if __name__ == "__main__":
    main()
