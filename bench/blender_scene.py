"""A Blender scene: a Strata model among ordinary objects, headless (issue 16): docs/images/blender_scene.png.

    .venv/bin/strata demo -o /tmp/demo_out --overwrite        # makes captured.glb
    .venv/bin/python bench/blender_scene.py [--model /tmp/demo_out/captured.glb] [--size 480x320 --samples 64]

The model is imported by the add-on (``strata_blender.importer.import_model``: its dynamic texture as an Emission
node graph), stood on a grey plane between a red cube and a metal sphere under a sun and a sky, and rendered with
Cycles through the Python of ``strata blender`` (``.venv-blender``). The model's Emission holds its captured light,
so it does not darken in the sun's shadow; it still casts a shadow on the plane, and the sphere reflects it.
Prints the render time; nothing is compared (the picture is for the docs).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from strata.apps.blender import ADDON, blender_python

# Runs inside Blender: JOB = {"model", "output", "width", "height", "samples", "addon" (the add-on's parent folder)}.
SCENE = r'''
import json, sys
import bpy
from mathutils import Matrix, Vector
job = json.loads(sys.argv[-1])
sys.path.insert(0, job["addon"])
from strata_blender.importer import import_model
from strata_blender.render import set_up

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
imported = import_model(bpy.context, job["model"])
set_up(scene, "cycles", job["samples"])
scene.cycles.filter_width = 1.5  # antialiased: a picture, not a comparison
scene.view_settings.view_transform = "AgX"
sky = scene.world.node_tree.nodes["Background"]
sky.inputs["Color"].default_value = (0.55, 0.65, 0.8, 1.0)
sky.inputs["Strength"].default_value = 0.6

# stand the model on z = 0 at the origin, about 1 unit tall: its world bounding box, from the evaluated meshes
meshes = [o for o in imported.objects if o.type == "MESH"]
bpy.context.view_layer.update()
corners = [o.matrix_world @ Vector(c) for o in meshes for c in o.bound_box]
lo = Vector([min(c[i] for c in corners) for i in range(3)])
hi = Vector([max(c[i] for c in corners) for i in range(3)])
scale = 1.0 / max(hi - lo)
centre = Vector(((lo.x + hi.x) / 2, (lo.y + hi.y) / 2, lo.z))
for root in (o for o in imported.objects if o.parent is None):
    root.matrix_world = Matrix.Scale(scale, 4) @ Matrix.Translation(-centre) @ root.matrix_world

def material(name, colour, metallic=0.0, roughness=0.5):
    m = bpy.data.materials.new(name)
    bsdf = m.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    return m

def add(op, material_, **kwargs):
    op(**kwargs)
    obj = bpy.context.active_object
    obj.data.materials.append(material_)
    return obj

add(bpy.ops.mesh.primitive_plane_add, material("floor", (0.45, 0.45, 0.42), roughness=0.8), size=6)
add(bpy.ops.mesh.primitive_cube_add, material("red", (0.6, 0.05, 0.04)), size=0.55, location=(-0.95, 0.3, 0.275),
    rotation=(0, 0, 0.5))
sphere = add(bpy.ops.mesh.primitive_uv_sphere_add, material("metal", (0.9, 0.9, 0.9), 1.0, 0.08), radius=0.33,
             location=(0.85, 0.35, 0.33), segments=48, ring_count=24)
bpy.ops.object.shade_smooth()
sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
sun.data.energy = 3.0
sun.rotation_euler = (0.75, 0.2, 0.6)
scene.collection.objects.link(sun)
camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
camera.data.lens = 40
camera.location = (0.4, -3.6, 1.5)
camera.rotation_euler = (Vector((0.0, 0.0, 0.45)) - camera.location).to_track_quat("-Z", "Y").to_euler()
scene.collection.objects.link(camera)
scene.camera = camera
scene.render.resolution_x, scene.render.resolution_y = job["width"], job["height"]
scene.render.filepath = job["output"]
bpy.ops.render.render(write_still=True)
print("strata-scene-ok")
'''


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=Path("/tmp/demo_out/captured.glb"))
    parser.add_argument("--output", type=Path, default=Path("docs/images/blender_scene.png"))
    parser.add_argument("--size", default="480x320", help="W×H pixels")
    parser.add_argument("--samples", type=int, default=64)
    args = parser.parse_args(argv)
    if not args.model.is_file():
        sys.exit(f"{args.model}: not found (make it with `.venv/bin/strata demo -o /tmp/demo_out --overwrite`)")
    width, height = (int(v) for v in args.size.lower().split("x"))
    job = {"model": str(args.model.resolve()), "output": str(args.output.resolve()), "width": width,
           "height": height, "samples": args.samples, "addon": str(ADDON.parent)}
    start = time.perf_counter()
    run = subprocess.run([str(blender_python()), "-c", SCENE, json.dumps(job)], capture_output=True, text=True)
    if "strata-scene-ok" not in run.stdout:
        sys.exit(run.stdout[-2000:] + run.stderr[-2000:])
    print(f"{args.output}: {width}×{height}, Cycles {args.samples} samples, {time.perf_counter() - start:.1f} s "
          "(Blender start, import and render)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
