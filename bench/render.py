"""Benchmark: frames per second of each dynamic-texture technique against a plain-texture baseline.

Every GPU technique (:mod:`strata.render.gpu`: ``blend``, ``packed``, ``single``) draws the same view of a
unit sphere (32×16 quads) carrying a 256×256 dynamic texture with k Y basis images and k/4 each for U and V
(k = 4, 16, 64), at 640×480 and 1920×1080, into an off-screen 8-bit framebuffer. The **baseline**, timed in
the same run on the same context, draws the same sphere with an ordinary material whose albedo is a
256×256 texture (the Phong program with ambient only: one texture fetch per pixel). Reported: fps and the
ratio fps / baseline fps (1.0 = as fast as a plain texture). Then scenes of 10 and 100 dynamic-textured
spheres (one shared model, k = 16, a 10-wide grid) at 640×480, against the same number of plain-textured
spheres.

Frames are timed with ``ctx.finish()`` after each so the GPU's queue is drained: at least ``--min-frames``
frames and ``--seconds`` of drawing per row, after one untimed warm-up frame (which also uploads the
textures, cached from then on). On llvmpipe (Mesa's CPU rasterizer) the numbers measure the shaders' work on
the CPU; on a GPU they measure the GPU.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from strata.core.camera import intrinsics, look_at
from strata.core.mesh import uv_sphere
from strata.render.gpu import TECHNIQUES, GpuRenderer
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject
from strata.synthetic.glossy import random_dynamic_model

RESOLUTIONS = ((640, 480), (1920, 1080))
BASES = (4, 16, 64)


def _fps(gpu: GpuRenderer, scene: Scene, size: tuple[int, int], technique: str, seconds: float, min_frames: int,
         camera_distance: float) -> float:
    w, h = size
    camera = look_at([0.0, -0.3 * camera_distance, camera_distance], [0, 0, 0], [0, 1, 0],
                     intrinsics(0.9 * h, w, h), w, h)
    fbo = gpu.ctx.simple_framebuffer((w, h))
    gpu.draw(scene, camera, technique, "object", fbo)
    gpu.ctx.finish()
    frames, start = 0, time.perf_counter()
    while frames < min_frames or time.perf_counter() - start < seconds:
        gpu.draw(scene, camera, technique, "object", fbo)
        gpu.ctx.finish()
        frames += 1
    fbo.release()
    return frames / (time.perf_counter() - start)


def _grid(count: int, make) -> Scene:
    objects = []
    for i in range(count):
        m = np.eye(4)
        m[:3, :3] *= 0.4
        m[:3, 3] = (i % 10 - 4.5, i // 10 - (count // 10 - 1) / 2, 0.0)
        objects.append(make(m))
    return Scene(tuple(objects), (DirectionalLight(np.array([0.0, 0.0, 1.0])),))


def _report(rows: list[dict], scene: str, size: tuple[int, int], technique: str, fps: float, baseline: float) -> None:
    rows.append({"scene": scene, "size": list(size), "technique": technique, "fps": fps, "baseline_fps": baseline,
                 "ratio": fps / baseline})
    print(f"{scene:>22s} {size[0]:>5d}×{size[1]:<4d} {technique:>9s} {fps:9.1f} {fps / baseline:8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="minimum drawing time per row")
    parser.add_argument("--min-frames", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="640×480 only, k = 4 and 16, 10 objects")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "out" / "render.json")
    args = parser.parse_args()
    resolutions, bases, crowds = (RESOLUTIONS[:1], BASES[:2], (10,)) if args.quick else (RESOLUTIONS, BASES, (10, 100))

    gpu = GpuRenderer()
    texture = np.random.default_rng(1).random((256, 256, 3)).astype(np.float32)
    plain = Material(texture=texture, ambient=1.0, diffuse=0.0)
    sphere = uv_sphere()
    rows: list[dict] = []
    renderer = f"{gpu.ctx.info['GL_RENDERER']} ({gpu.ctx.info['GL_VERSION']})"
    print(f"GL: {renderer}; CPU {platform.processor() or platform.machine()}")
    print(f"{'scene':>22s} {'size':>10s} {'technique':>9s} {'fps':>9s} {'÷ plain':>8s}")
    for size in resolutions:
        baseline = _fps(gpu, Scene((SceneObject(sphere, material=plain),)), size, "single", args.seconds,
                        args.min_frames, 2.6)
        _report(rows, "1 sphere, plain", size, "texture", baseline, baseline)
        for k in bases:
            model = random_dynamic_model((k, max(1, k // 4), max(1, k // 4)))
            scene = Scene((SceneObject.dynamic(model),), (DirectionalLight(np.array([0.0, 0.0, 1.0])),))
            for technique in TECHNIQUES:
                fps = _fps(gpu, scene, size, technique, args.seconds, args.min_frames, 2.6)
                _report(rows, f"1 sphere, k={k}", size, technique, fps, baseline)
    model = random_dynamic_model((16, 4, 4))
    for count in crowds:
        size = RESOLUTIONS[0]
        baseline = _fps(gpu, _grid(count, lambda m: SceneObject(sphere, m, plain)), size, "single", args.seconds,
                        args.min_frames, 12.0)
        _report(rows, f"{count} spheres, plain", size, "texture", baseline, baseline)
        scene = _grid(count, lambda m: SceneObject.dynamic(model, m))
        for technique in TECHNIQUES:
            fps = _fps(gpu, scene, size, technique, args.seconds, args.min_frames, 12.0)
            _report(rows, f"{count} spheres, k=16", size, technique, fps, baseline)
    gpu.release()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"renderer": renderer, "rows": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
