"""Benchmark: frames per second of a three-tier object (§6.2) against its DT-only and displacement-only parts.

One model, made in the run: the light stage's relief (:mod:`strata.synthetic.light_stage`, ``--size``) fitted
as a relightable dynamic texture (``--basis``, from 48 lights) over its quad, and its true height field as the
displacement (:func:`strata.model.relief.height_field_displacement`). Three ways to draw it, timed through
:class:`strata.render.frame_renderer.FrameRenderer` (what ``strata render`` and ``strata view`` use, frame read
back included) at ``--frame`` pixels, from the front and from a grazing view:

* **DT only**: the dynamic texture on the flat quad (technique ``single``, per-pixel look-up): the baseline;
* **displacement only**: the relief ray cast by ``tetra``, Lambert-shaded by its normal map;
* **three tiers**: the relief ray cast by ``tetra`` with the dynamic texture blended at the hit in the same
  fragment (one pass).

Each row: at least ``--min-frames`` frames and ``--seconds`` of drawing after a warm-up frame; fps and the ratio
to the DT-only fps of the same view, measured in this run. On llvmpipe (Mesa's CPU rasterizer) the numbers
measure the shaders' work on the CPU; on a GPU they measure the GPU.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from strata.core.camera import Camera, intrinsics, look_at
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relief import height_field_displacement
from strata.model.relightable import fit_relightable
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Scene, SceneObject
from strata.synthetic.light_stage import light_directions, relief_height, render_light_stage, scene_layout

LIGHT = np.array([0.3, 0.4, 0.866]) / np.linalg.norm([0.3, 0.4, 0.866])  # surface frame


def _fps(renderer: FrameRenderer, scene: Scene, camera: Camera, seconds: float, min_frames: int) -> float:
    renderer.render(scene, camera)  # warm-up: compiles, uploads
    frames, start = 0, time.perf_counter()
    while frames < min_frames or time.perf_counter() - start < seconds:
        renderer.render(scene, camera)
        frames += 1
    return frames / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x192", help="light-stage image size WxH (default 256x192)")
    parser.add_argument("--basis", default="8,2,2", help="basis counts Y,U,V (default 8,2,2)")
    parser.add_argument("--frame", default="640x480", help="frame size WxH (default 640x480)")
    parser.add_argument("--relief", type=float, default=0.05, help="relief height in quad units (default 0.05)")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--min-frames", type=int, default=5)
    args = parser.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    fw, fh = (int(v) for v in args.frame.split("x"))
    c0, r0, c1, r1 = scene_layout(w, h)["relief"]
    train, _ = light_directions(48, 1)
    images = np.stack([render_light_stage(d, (w, h))[r0:r1, c0:c1] for d in train]).astype(np.float32)
    basis = tuple(int(v) for v in args.basis.split(","))
    model = fit_relightable(images, train, DynamicTextureConfig(basis=basis)).stored()
    height = relief_height(c1 - c0, r1 - r0)
    dmap = height_field_displacement(model.mesh, args.relief * height / max(float(np.abs(height).max()), 1e-12))
    K = intrinsics(1.2 * fw, fw, fh)
    views = {"front": look_at(np.array([0.0, 0.0, 1.3]), np.zeros(3), np.array([0.0, 1.0, 0.0]), K, fw, fh),
             "grazing": look_at(np.array([0.0, -1.1, 0.35]), np.zeros(3), np.array([0.0, 0.0, 1.0]), K, fw, fh)}
    light = (DirectionalLight(LIGHT),)
    scenes = {"DT only": ("single", Scene((SceneObject.dynamic(model),), light)),
              "displacement only": ("tetra", Scene((SceneObject.displaced(dmap),), light)),
              "three tiers": ("tetra", Scene((SceneObject.displaced(dmap, appearance=model),), light))}
    print(f"{platform.node()}: relief {c1 - c0}×{r1 - r0} texels, basis {args.basis}, frame {fw}×{fh}")
    print(f"{'view':8s} {'drawn as':18s} {'technique':9s} {'fps':>8s} {'÷ DT only':>10s}")
    for view, camera in views.items():
        baseline = None
        for name, (technique, scene) in scenes.items():
            renderer = FrameRenderer(technique)
            try:
                fps = _fps(renderer, scene, camera, args.seconds, args.min_frames)
            finally:
                renderer.release()
            baseline = baseline or fps
            print(f"{view:8s} {name:18s} {technique:9s} {fps:8.2f} {fps / baseline:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
