"""Headless renders of a Strata model from OpenCV cameras, run inside Blender (``strata blender render``).

    python render.py JOB.json        # with bpy importable (the .venv-blender environment)

JOB is ``{"model", "cameras": [cameras.json entries], "light": [x, y, z] or null (Strata's world), "engine":
"eevee" | "cycles", "samples", "dicing" (pixels, optional), "output"}``. Each camera is written to
``output/<stem of file>.png`` as ``strata render`` names it, and one line ``strata-progress <n> <file>`` goes
to stdout after it, for the CLI's progress bar; a file that is not a Strata model ends it with
``strata-error <message>`` and exit status 2.

The frame matches ``strata render``: 8-bit sRGB (view transform Standard, no look, exposure 0, gamma 1, no
dither), a black background (the world's Background at strength 0), resolution 100 %. With one sample the pixel
filter is shrunk to its minimum (0.01 px), so each pixel is the one sample at its centre, as the CPU reference
draws; more samples use Blender's antialiasing filter (1.5 px) instead. A displaced model is diced by Cycles'
adaptive subdivision into micropolygons of about ``dicing`` pixels (default 1); EEVEE subdivides it uniformly.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

if __package__ in (None, ""):  # run as a script: make the relative imports find the add-on beside this file
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    __package__ = Path(__file__).resolve().parent.name
    importlib.import_module(__package__)

from .cameras import blender_camera  # after the package is set up above
from .glb import StrataFileError
from .importer import import_model

ENGINES = {"eevee": "BLENDER_EEVEE", "cycles": "CYCLES"}


def black_world(scene: bpy.types.Scene) -> None:
    world = bpy.data.worlds.new("Strata black")
    if world.node_tree is None:  # Blender < 5 makes the world's nodes only on request (5.0 always has them)
        world.use_nodes = True
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    background.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    background.inputs["Strength"].default_value = 0.0
    scene.world = world


def set_up(scene: bpy.types.Scene, engine: str, samples: int, dicing: float = 1.0) -> None:
    """The render settings of the module docstring."""
    scene.render.engine = ENGINES[engine]
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.dither_intensity = 0.0
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.color_depth = "8"
    scene.display_settings.display_device = "sRGB"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    if engine == "cycles":
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.use_denoising = False
        scene.cycles.filter_width = 0.01 if samples == 1 else 1.5
        scene.cycles.dicing_rate = dicing
    else:
        scene.eevee.taa_render_samples = samples
        scene.render.filter_size = 0.0 if samples == 1 else 1.5
    black_world(scene)


def place_camera(obj: bpy.types.Object, scene: bpy.types.Scene, entry: dict, world_from_strata: np.ndarray) -> None:
    """Set ``obj`` (a camera) and the resolution from one cameras.json entry (:mod:`.cameras`)."""
    cam = blender_camera(entry["K"], entry["R"], entry["t"], entry["width"], entry["height"], world_from_strata)
    obj.matrix_world = Matrix(cam.matrix_world.tolist())
    data = obj.data
    data.type = "PERSP"
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = cam.sensor_width
    data.lens_unit = "MILLIMETERS"
    data.lens = cam.lens
    data.shift_x, data.shift_y = cam.shift_x, cam.shift_y
    # near and far far enough apart for any model in view, relative to the camera's distance to the origin
    distance = float(np.linalg.norm(cam.matrix_world[:3, 3])) + 1.0
    data.clip_start, data.clip_end = 1e-4 * distance, 1e4 * distance
    scene.render.resolution_x, scene.render.resolution_y = cam.width, cam.height
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = cam.pixel_aspect_x, cam.pixel_aspect_y


def run(job: dict) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    imported = import_model(bpy.context, job["model"], job.get("light"))
    set_up(scene, job["engine"], int(job["samples"]), float(job.get("dicing", 1.0)))
    obj = bpy.data.objects.new("Strata camera", bpy.data.cameras.new("Strata camera"))
    scene.collection.objects.link(obj)
    scene.camera = obj
    output = Path(job["output"])
    for n, entry in enumerate(job["cameras"], start=1):
        place_camera(obj, scene, entry, imported.world_from_strata)
        name = f"{Path(entry.get('file') or 'view').stem}.png"  # as strata render names it
        scene.render.filepath = str(output / name)
        bpy.ops.render.render(write_still=True)
        print(f"strata-progress {n} {name}", flush=True)


if __name__ == "__main__":
    try:
        run(json.loads(Path(sys.argv[-1]).read_text()))
    except StrataFileError as exc:  # one line the CLI passes on
        print(f"strata-error {exc}", flush=True)
        sys.exit(2)
