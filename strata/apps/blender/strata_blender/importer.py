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

from .glb import DISPLACEMENT, EXTENSION, StrataFileError, read_displacement, read_dynamic_texture, read_glb
from .nodes import NORMAL_ATTRIBUTE, build_material

Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
LIGHT_NAME = "Strata light"


@dataclass
class Imported:
    objects: list  # the objects the glTF importer made
    materials: list  # the materials now drawing the dynamic texture
    world_from_strata: np.ndarray  # 4×4: Strata's world → Blender's world
    parameter: str | None  # the dynamic texture's "view" or "light"; None for a displacement map alone
    light: bpy.types.Object | None  # the sun driving a light-dependent texture or a displacement map's shading
    displaced: bool  # STRATA_displacement drawn as true displacement over adaptive subdivision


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


def load_png(data: bytes, path: Path, name: str) -> bpy.types.Image:
    """A PNG (bytes) as a Non-Color, channel-packed image packed into the .blend.

    Blender loads images from files, so it is written to ``path`` first; packing keeps the original bytes.
    Channel-packed alpha is neither premultiplied nor used as coverage, so a fourth plane is read as stored.
    """
    path.write_bytes(data)
    image = bpy.data.images.load(str(path))
    image.name = name
    image.colorspace_settings.name = "Non-Color"
    image.alpha_mode = "CHANNEL_PACKED"
    image.pack()
    return image


def plane_images(name: str, texture, folder: Path) -> list:
    """Each channel's RGBA PNGs (:func:`load_png`), four planes each."""
    return [[load_png(data, folder / f"{channel.name}{n}.png",
                      f"{name} {channel.name} planes {4 * n}-{min(4 * n + 3, channel.planes - 1)}")
             for n, data in enumerate(channel.images)] for channel in texture.channels]


def uniform_levels(faces: int, target: int = 1 << 16) -> int:
    """Uniform subdivision steps for engines without adaptive dicing: about ``target`` quads in all. Each
    triangle becomes 3 quads, each step ×4: ⌈log₄(target / 3F)⌉ in 1..6."""
    return int(min(6, max(1, np.ceil(np.log(target / (3.0 * max(faces, 1))) / np.log(4.0)))))


def subdivide(obj: bpy.types.Object) -> None:
    """Prepare a displaced object: the vertex normals as the attribute :data:`NORMAL_ATTRIBUTE` (the displacement
    directions N, per vertex, which subdivision blends linearly as the file's barycentric N), and a Simple
    subdivision modifier with Cycles' adaptive subdivision (dicing by the scene's rate in pixels). Simple keeps
    the base triangles flat and their UVs and N linear, as S = P + d N needs; Catmull–Clark would smooth them.
    Engines without adaptive subdivision (EEVEE) subdivide uniformly (:func:`uniform_levels`) instead."""
    mesh = obj.data
    normals = np.zeros((len(mesh.vertices), 3), np.float32)
    corners = np.zeros(len(mesh.loops), np.int64)
    mesh.loops.foreach_get("vertex_index", corners)
    split = np.zeros((len(mesh.loops), 3), np.float32)
    mesh.corner_normals.foreach_get("vector", split.ravel())  # the file's NORMALs (custom normals) per corner
    normals[corners] = split  # the importer keeps glTF's vertices, so each vertex's corners share one normal
    attribute = mesh.attributes.get(NORMAL_ATTRIBUTE) or mesh.attributes.new(NORMAL_ATTRIBUTE, "FLOAT_VECTOR",
                                                                              "POINT")
    attribute.data.foreach_set("vector", normals.ravel())
    modifier = obj.modifiers.new("Strata displacement", "SUBSURF")
    modifier.subdivision_type = "SIMPLE"
    modifier.uv_smooth = "NONE"
    modifier.levels = 0  # the viewport shows the base mesh
    modifier.render_levels = uniform_levels(len(mesh.polygons))
    modifier.use_adaptive_subdivision = True
    modifier.adaptive_space = "PIXEL"
    modifier.adaptive_pixel_size = 1.0  # times the scene's dicing rate (cycles.dicing_rate)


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
    """Import ``path``, rebuild its dynamic texture and displacement map and, for a light-dependent texture or a
    displacement map alone (shaded by its normal map), add the driving sun lamp (toward ``light_direction`` in
    Strata's world; default :func:`default_light`)."""
    glb = read_glb(path)
    displacement = read_displacement(glb)
    # a displacement map alone is drawn grey; without either extension this says the texture is missing
    texture = read_dynamic_texture(glb) if displacement is None or EXTENSION in glb.material_extensions else None
    before = set(bpy.data.objects)
    result = bpy.ops.import_scene.gltf(filepath=str(path))
    if "FINISHED" not in result:
        raise StrataFileError(f"{path}: file: Blender's glTF importer refused it")
    objects = [o for o in bpy.data.objects if o not in before]
    to_world = world_from_strata(glb)
    light = None
    if texture is None or texture.parameter == "light":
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
                images = plane_images(material.name, texture, Path(tmp)) if texture is not None else []
                maps = [] if displacement is None else [
                    load_png(data, Path(tmp) / f"{kind}.png", f"{material.name} {kind}")
                    for kind, data in (("height", displacement.height_image), ("normals", displacement.normal_image))]
                build_material(material, texture, images, light, displacement, maps)
                material["strata_extension"] = EXTENSION if texture is not None else DISPLACEMENT
                materials.append(material)
            if displacement is not None and any(s.material in materials for s in obj.material_slots):
                subdivide(obj)
    if not materials:
        raise StrataFileError(f"{path}: materials[0]: no imported mesh uses it")
    return Imported(objects, materials, to_world, None if texture is None else texture.parameter, light,
                    displacement is not None)
