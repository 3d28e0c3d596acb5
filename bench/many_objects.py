"""Benchmark: scenes of many dynamic-texture objects (thesis §6.1.2: 10 objects at 35 fps in 2005): 100 instances of
one model against one object of the same total screen coverage, and against one object of one instance's size,
GPU ``single`` technique, pixel granularity, levels of detail at ``--detail`` pixels (the viewer's default).

    .venv/bin/python bench/many_objects.py [--frame 640x480 --seconds 2 --basis 16,4,4]

The model (a unit sphere with a 256×256 view-dependent texture, k = 16 + 4 + 4 basis images) is uploaded once:
all its instances are scene objects holding the same DynamicModel, and the renderer caches textures, table and
vertex buffers per model object (``GpuRenderer.cache.created`` is printed: the GL objects made, equal for 1 and
100). The 100 instances stand on a 10 × 10 grid, each scaled so the summed covered pixels equal the one
object's (measured from the frames' depth, printed). Each frame is ``GpuRenderer.render``: drawn offscreen and
read back (colour and depth) to numpy. The ratio fps(100 instances) / fps(1 object) is the cost of the per-object
work (uniforms, draw calls, coefficient set-up) beyond the pixels; the pixel work is the same in both.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.mesh import uv_sphere
from strata.render.frame_renderer import VIEWER_DETAIL
from strata.render.gpu import GpuRenderer
from strata.render.gpu.base import View
from strata.render.scene import DirectionalLight, Scene, SceneObject
from strata.synthetic.glossy import random_dynamic_model


def grid_scene(model, count: int, radius: float, spacing: float) -> Scene:
    """``count`` instances of ``model`` (unit sphere) of ``radius`` on a ⌈√count⌉-wide grid centred at 0."""
    side = int(np.ceil(np.sqrt(count)))
    objects = []
    for i in range(count):
        m = np.eye(4)
        m[:3, :3] *= radius
        m[:3, 3] = ((i % side - (side - 1) / 2) * spacing, (i // side - (side - 1) / 2) * spacing, 0.0)
        objects.append(SceneObject.dynamic(model, m, name=f"instance {i}"))
    return Scene(tuple(objects), (DirectionalLight(np.array([0.0, 0.0, 1.0])),))


def coverage(gpu: GpuRenderer, scene: Scene, camera: Camera) -> int:
    return int(np.isfinite(gpu.render(scene, camera, "single", "pixel").depth).sum())


def fps(gpu: GpuRenderer, scene: Scene, camera: Camera, seconds: float, min_frames: int = 5) -> float:
    gpu.render(scene, camera, "single", "pixel")  # warm-up: uploads, program links
    frames, start = 0, time.perf_counter()
    while frames < min_frames or time.perf_counter() - start < seconds:
        gpu.render(scene, camera, "single", "pixel")  # read back included: it waits for the frame
        frames += 1
    return frames / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", default="640x480")
    parser.add_argument("--seconds", type=float, default=2.0, help="drawing time per measurement")
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--basis", default="16,4,4")
    parser.add_argument("--sphere", default="16x32", help="the mesh: rings×segments of the UV sphere")
    parser.add_argument("--no-instancing", action="store_true", help="one draw call per object (a uniform loop)")
    parser.add_argument("--detail", type=float, default=VIEWER_DETAIL,
                        help="level-of-detail tolerance in pixels (0: always the full mesh)")
    args = parser.parse_args(argv)
    w, h = (int(v) for v in args.frame.lower().split("x"))
    rings, segments = (int(v) for v in args.sphere.lower().split("x"))
    model = replace(random_dynamic_model(tuple(int(v) for v in args.basis.split(","))),
                    mesh=uv_sphere(1.0, rings, segments))
    camera = look_at([0.0, -0.5, 12.0], [0, 0, 0], [0, 1, 0], intrinsics(0.9 * h, w, h), w, h)
    gpu = GpuRenderer(instancing=not args.no_instancing, detail=args.detail or None)
    one = grid_scene(model, 1, 2.4, 0.0)
    spacing = 0.9 * 12.0 * min(w, h) / (0.9 * h) / np.ceil(np.sqrt(args.count))  # the grid fills the view
    many = grid_scene(model, args.count, 2.4 / np.sqrt(args.count), spacing)
    # equal summed coverage: rescale the instances by √(ratio) once (perspective makes it not exactly 1/√n)
    ratio = coverage(gpu, one, camera) / coverage(gpu, many, camera)
    small = 2.4 / np.sqrt(args.count) * np.sqrt(ratio)
    many = grid_scene(model, args.count, small, spacing)
    created = gpu.cache.created
    rows = []
    for name, scene in (("1 object", one), (f"{args.count} instances", many),
                        ("1 small object", grid_scene(model, 1, small, 0.0))):
        rate = fps(gpu, scene, camera, args.seconds)
        rows.append((name, coverage(gpu, scene, camera), rate))
    print(f"{w}×{h}, single technique, pixel granularity, basis {args.basis}, sphere {rings}×{segments} "
          f"({len(model.mesh.faces)} triangles), {'uniform loop' if args.no_instancing else 'instanced'}, "
          f"GL: {gpu.ctx.info['GL_RENDERER']}")
    print(f"{'scene':>14s} {'covered px':>11s} {'fps':>8s}")
    for name, px, rate in rows:
        print(f"{name:>14s} {px:>11d} {rate:8.1f}")
    print(f"ratio fps({rows[1][0]}) / fps({rows[0][0]}): {rows[1][2] / rows[0][2]:.2f} (the same pixels in all); "
          f"/ fps({rows[2][0]}): {rows[1][2] / rows[2][2]:.2f} (the same pixels per object); GL objects made by "
          f"the {args.count}-instance frames: {gpu.cache.created - created}")
    if gpu.detail is not None:
        view = View(many, camera, np.eye(4))
        used = [(len(model.mesh.faces if mesh is None else mesh.faces), len(members))
                for mesh, members in gpu.by_level_of_detail(view, list(many.objects))]
        print(f"levels of detail at {gpu.detail} px: " + ", ".join(f"{n} instances of {f} triangles" for f, n in used))
    gpu.release()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
