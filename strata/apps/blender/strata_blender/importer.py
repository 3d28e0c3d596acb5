"""Importing a Strata ``.glb`` into the current Blender scene.

Blender's own glTF importer brings in the mesh, its UVs, the node tree (the root's rotation to +Y up, a
relightable model's capture camera) and the mean texture; this module then reads ``STRATA_dynamic_texture``
from the file itself and replaces the material's nodes by the dynamic texture's graph (:mod:`.nodes`).

Frames. Strata's world is the root node's parent frame (docs/model_file.md, "Up"): a point X there is, in
Blender's world, X_b = C · G₀ · X, with G₀ the root node's local transform and C = [[1, 0, 0], [0, 0, −1],
[0, 1, 0]] the importer's turn from glTF's +Y up to Blender's +Z up. :func:`world_from_strata` returns C · G₀;
``strata blender render`` places its cameras and its light with it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from .glb import EXTENSION, StrataFileError, read_dynamic_texture, read_glb
from .nodes import build_material

Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
LIGHT_NAME = "Strata light"


@dataclass
class Imported:
    objects: list  # the objects the glTF importer made
    materials: list  # the materials now drawing the dynamic texture
    world_from_strata: np.ndarray  # 4×4: Strata's world → Blender's world
    parameter: str  # "view" or "light"
    light: bpy.types.Object | None  # the sun driving a light-dependent texture


def world_from_strata(glb) -> np.ndarray:
    """C · G₀: Strata's world (the root node's parent frame) → Blender's world."""
    return Y_UP_TO_Z_UP @ glb.node_matrix(glb.json.get("scenes", [{}])[glb.json.get("scene", 0)]["nodes"][0])


def default_light(glb) -> np.ndarray:
    """``strata render``'s default light in Strata's world: from the capture camera (the camera node below the
    root: a glTF camera looks down its local −z, so its +z points from the surface toward it), else
    (0.3, 0.5, 0.81) normalized."""
    root = glb.json.get("scenes", [{}])[glb.json.get("scene", 0)]["nodes"][0]
    for child in glb.json["nodes"][root].get("children", []):
        if "camera" in glb.json["nodes"][child]:
            return glb.node_matrix(child)[:3, 2]
    return np.array([0.3, 0.5, 0.81]) / np.linalg.norm([0.3, 0.5, 0.81])


def plane_images(name: str, texture, folder: Path) -> list:
    """Each channel's RGBA PNGs loaded as Non-Color, channel-packed byte images, packed into the .blend.

    Blender loads images from files, so each PNG is written to ``folder`` first; packing keeps the original bytes.
    Channel-packed alpha is neither premultiplied nor used as coverage, so the fourth plane is read as stored.
    """
    out = []
    for channel in texture.channels:
        images = []
        for n, data in enumerate(channel.images):
            path = folder / f"{channel.name}{n}.png"
            path.write_bytes(data)
            image = bpy.data.images.load(str(path))
            image.name = f"{name} {channel.name} planes {4 * n}-{min(4 * n + 3, channel.planes - 1)}"
            image.colorspace_settings.name = "Non-Color"
            image.alpha_mode = "CHANNEL_PACKED"
            image.pack()
            images.append(image)
        out.append(images)
    return out


def sun(context: bpy.types.Context, world_direction: np.ndarray) -> bpy.types.Object:
    """The scene's Strata light (a sun lamp, made if missing) turned so its +Z points along ``world_direction``."""
    from mathutils import Vector

    light = bpy.data.objects.get(LIGHT_NAME)
    if light is None or light.type != "LIGHT":
        light = bpy.data.objects.new(LIGHT_NAME, bpy.data.lights.new(LIGHT_NAME, "SUN"))
        context.scene.collection.objects.link(light)
    light.rotation_mode = "QUATERNION"
    light.rotation_quaternion = Vector(world_direction).to_track_quat("Z", "Y")
    return light


def import_model(context: bpy.types.Context, path: str | Path, light_direction=None) -> Imported:
    """Import ``path``, rebuild its dynamic texture and, for a light-dependent one, add the driving sun lamp
    (toward ``light_direction`` in Strata's world; default :func:`default_light`)."""
    glb = read_glb(path)
    texture = read_dynamic_texture(glb)
    before = set(bpy.data.objects)
    result = bpy.ops.import_scene.gltf(filepath=str(path))
    if "FINISHED" not in result:
        raise StrataFileError(f"{path}: file: Blender's glTF importer refused it")
    objects = [o for o in bpy.data.objects if o not in before]
    to_world = world_from_strata(glb)
    light = None
    if texture.parameter == "light":
        direction = default_light(glb) if light_direction is None else np.asarray(light_direction, np.float64)
        light = sun(context, to_world[:3, :3] @ direction)
    gltf_material = (glb.json.get("materials") or [{}])[0].get("name")
    materials = []
    with tempfile.TemporaryDirectory(prefix="strata-blender-") as tmp:
        for obj in objects:
            if obj.type != "MESH":
                continue
            for slot in obj.material_slots:
                material = slot.material
                if material is None or material in materials:
                    continue
                if gltf_material is not None and not material.name.startswith(gltf_material):
                    continue
                build_material(material, texture, plane_images(material.name, texture, Path(tmp)), light)
                material["strata_extension"] = EXTENSION
                materials.append(material)
    if not materials:
        raise StrataFileError(f"{path}: materials[0]: no imported mesh uses it")
    return Imported(objects, materials, to_world, texture.parameter, light)
