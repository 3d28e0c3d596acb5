"""Benchmark: the scan route's three-tier model (§6.2) against a dynamic texture on the true mesh, on held-out
lights and a held-out view of a Mitsuba 3 light stage.

The stage (:mod:`strata.synthetic.mitsuba_stage`, rendered into ``--stage`` once and reused): the Stanford bunny
(``--scan``, default ``../shared/data/stanford_bunny/bun_zipper.ply``) from ``--views`` perspective views under
``--lights`` distant lights; ``--test-lights`` of the lights and view ``--test-view`` are held out. Trained on
the other views under the other lights, three models, each with the relightable fit at ``--budget`` B/texel:

* **three-tier**: the scan route (:func:`strata.model.scan_model.build_scan_model`): the scan decimated to
  ``--faces``, the displacement baked onto it, the texture warped through the displaced surface; drawn by the
  CPU tetrahedral ray caster (``software-tetra``);
* **DT on the true mesh**: the same fit over an atlas of the scan lightly decimated to ``--true-faces``, warped
  through that mesh, drawn rasterized (``software``) — the reference the three tiers should approach;
* **DT on the base**: the same fit over the three-tier's base without its displacement, warped through the
  base: what the meso tier adds.

Scores: masked PSNR and SSIM (sRGB 8-bit, :mod:`strata.eval.relight`) over each held-out photo's mask, mean
over the photos of each set; bytes: the .glb file. ``--image`` writes a held-out photo | three-tier | DT on the
true mesh strip.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from strata.capture.lit_capture import lit_capture
from strata.cli.displace import read_mesh
from strata.core.colour import linear_to_srgb8
from strata.core.mesh import TriangleMesh
from strata.eval.relight import masked_ssim, psnr
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.model.displacement_bake import bake_displacement
from strata.model.scan_model import LitPhotos, ScanConfig, build_scan_model, fit_light_appearance, world_lights
from strata.model.simplify import decimate
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene, SceneObject
from strata.synthetic.mitsuba_stage import INFO_FILE, StageConfig, read_stage_info, write_mitsuba_capture

ROOT = Path(__file__).resolve().parents[1]


def load_photos(stage: Path) -> tuple[LitPhotos, list[str]]:
    capture, photos, camera_lights = lit_capture(stage)
    masks = [capture.mask(i) for i in range(len(capture))]
    return (LitPhotos(photos, masks, capture.cameras, world_lights(capture.cameras, camera_lights), str(stage)),
            [p.name for p in capture.images])


def scores(objects: SceneObject, technique: str, photos: LitPhotos, keep: np.ndarray) -> tuple[float, float, list]:
    renderer = FrameRenderer(technique)
    p, s, frames = [], [], []
    for k in keep:
        scene = Scene((objects,), (DirectionalLight(photos.lights[k]),))
        frame = linear_to_srgb8(renderer.render(scene, photos.cameras[k]).colour)
        mask = photos.masks[k]
        p.append(psnr(frame, photos.photos[k], mask))
        s.append(masked_ssim(frame, photos.photos[k], mask))
        frames.append(frame)
    return float(np.mean(p)), float(np.mean(s)), frames


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scan", type=Path, default=ROOT.parent / "shared/data/stanford_bunny/bun_zipper.ply")
    parser.add_argument("--stage", type=Path, default=ROOT / "bench/out/scan_bunny_stage")
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--lights", type=int, default=48)
    parser.add_argument("--test-lights", type=int, default=8)
    parser.add_argument("--test-view", type=int, default=1)
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--spp", type=int, default=8)
    parser.add_argument("--faces", type=int, default=4000)
    parser.add_argument("--true-faces", type=int, default=20000)
    parser.add_argument("--texture", type=int, default=256)
    parser.add_argument("--budget", type=float, default=9.0)
    parser.add_argument("--image", type=Path, default=None)
    args = parser.parse_args()
    scan = read_mesh(args.scan, "--scan")
    if not (args.stage / INFO_FILE).is_file():
        w, h = (int(v) for v in args.size.split("x"))
        started = time.perf_counter()
        write_mitsuba_capture(args.stage, scan, StageConfig(size=(w, h), views=args.views, lights=args.lights,
                                                            spp=args.spp, test_lights=args.test_lights,
                                                            test_views=(args.test_view,)))
        print(f"rendered the stage into {args.stage} in {time.perf_counter() - started:.1f} s")
    info = read_stage_info(args.stage)
    photos, names = load_photos(args.stage)
    view_of = np.array([int(n.split("_")[0][1:]) for n in names])
    light_of = np.array([int(n.split("_")[1][1:4]) for n in names])
    test_lights, test_views = set(info["test_lights"]), set(info["test_views"])
    held_light = np.isin(light_of, list(test_lights))
    held_view = np.isin(view_of, list(test_views))
    train = np.flatnonzero(~held_light & ~held_view)
    sets = {"held-out lights": np.flatnonzero(held_light & ~held_view),
            "held-out view": np.flatnonzero(held_view & ~held_light),
            "both held out": np.flatnonzero(held_light & held_view)}
    training = photos.subset(train)
    print(f"{len(train)} training photos ({len(set(view_of[train]))} views × {len(set(light_of[train]))} lights); "
          + ", ".join(f"{k}: {len(v)}" for k, v in sets.items()))

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        three = build_scan_model(scan, training, ScanConfig(faces=args.faces, texture=args.texture,
                                                            budget=args.budget))
        path = write_displaced_glb(Path(tmp) / "three.glb", three.displacement, three.appearance.model)
        obj = SceneObject.displaced(three.displacement, appearance=three.appearance.model.stored())
        rows.append(("three-tier (scan route)", obj, "software-tetra", path.stat().st_size, three.appearance,
                     time.perf_counter() - started))

        started = time.perf_counter()
        v, f = decimate(scan.positions, scan.faces, args.true_faces)
        true_base = bake_displacement(scan, TriangleMesh(v, f), args.texture).base  # only its atlas is used
        true_dt = fit_light_appearance(true_base, scan, training, (args.texture, args.texture), budget=args.budget)
        path = write_model_glb(Path(tmp) / "true.glb", true_dt.model)
        rows.append((f"DT on the true mesh ({len(f)} faces)", SceneObject.dynamic(true_dt.model.stored()), "software",
                     path.stat().st_size, true_dt, time.perf_counter() - started))

        started = time.perf_counter()
        base = three.displacement.base
        base_dt = fit_light_appearance(base, base, training, three.displacement.size, budget=args.budget)
        path = write_model_glb(Path(tmp) / "base.glb", base_dt.model)
        rows.append((f"DT on the base ({len(base.faces)} faces), no displacement",
                     SceneObject.dynamic(base_dt.model.stored()), "software", path.stat().st_size, base_dt,
                     time.perf_counter() - started))

    print(f"\nscan {args.scan.name} ({len(scan.faces)} faces); {args.texture}² atlas; budget {args.budget:g} B/texel")
    head = " | ".join(f"{k} PSNR / SSIM" for k in sets)
    print(f"| model | {head} | bytes | basis | build |")
    print("|---" * (len(sets) + 4) + "|")
    strips = {}
    for name, obj, technique, nbytes, fit, seconds in rows:
        cells = []
        for key, keep in sets.items():
            p, s, frames = scores(obj, technique, photos, keep)
            cells.append(f"{p:.2f} dB / {s:.4f}")
            strips.setdefault(key, []).append(frames)
        print(f"| {name} | {' | '.join(cells)} | {nbytes:,} | {'/'.join(map(str, fit.report.basis))} | "
              f"{seconds:.1f} s |")
    if args.image is not None:
        key = "held-out view"
        k = int(np.argmax([photos.lights[i] @ [0.0, 0.3, 1.0] for i in sets[key]]))  # a frontal light
        panels = [photos.photos[sets[key][k]], strips[key][0][k], strips[key][1][k]]
        Image.fromarray(np.concatenate(panels, axis=1)).resize(
            (3 * panels[0].shape[1] * 2, panels[0].shape[0] * 2), Image.NEAREST).save(args.image)
        print(f"wrote {args.image} (held-out photo | three-tier | DT on the true mesh)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
