"""Scene files: several models and ordinary meshes placed with transforms, and the lights (JSON).

Accepted wherever a MODEL is (``strata render``, ``strata view``): a ``.glb`` model file is a scene of that
one model where its file puts it (dynamic-textured, or displaced when it carries ``STRATA_displacement``; a
relightable model on its image plane in the capture's world, lit from its camera unless a light is given,
:mod:`strata.model.image_plane`), a mesh file
(PLY, OBJ, STL, OFF) one ordinary mesh; a ``.json`` file is read as
below. Paths are relative to the scene file. Colours are linear RGB; directions are world-frame unit vectors
pointing toward the light.

```json
{
  "objects": [
    {"model": "buddha.glb", "translate": [0, 0, 0], "rotate": [0, 30, 0], "scale": 1.0},
    {"mesh": "floor.ply", "material": {"colour": [0.5, 0.5, 0.5], "texture": "tiles.png", "ambient": 0.2,
                                       "diffuse": 0.8, "specular": 0.3, "shininess": 32}},
    {"mesh": "box.obj", "transform": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2], [0, 0, 0, 1]]}
  ],
  "lights": [{"direction": [0.3, 0.5, 0.8], "colour": [1, 1, 1]}],
  "ambient": [1, 1, 1], "background": [0, 0, 0], "up": [0, 1, 0]
}
```

An object's transform is either ``transform`` (a 4×4 model → world similarity) or ``scale``, then ``rotate``
(degrees about x, then y, then z), then ``translate``. ``mesh`` files are read by trimesh (PLY, OBJ, STL, glTF
…); a mesh with texture coordinates uses its file's texture unless the material names one (sRGB images are
converted to linear); its coordinates, whose v grows upward in OBJ and PLY, are turned to glTF's top-left origin
(:func:`~strata.exchange.mesh_file.texture_coordinates`), as ``strata displace`` reads them. Without
``lights`` a scene gets one light from the default direction. ``up`` is the world's up axis, which framing
and orbiting cameras keep upright (default +y).
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from strata.core import fields
from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.images import check_image_size, read_image
from strata.core.jsonio import read_json
from strata.core.mesh import TriangleMesh
from strata.exchange.mesh_file import load_trimesh, texture_coordinates
from strata.exchange.model_file import StoredModel, read_any_glb
from strata.model.displacement_bake import DisplacementMap
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject

MESH_FILES = (".ply", ".obj", ".stl", ".off")
DEFAULT_LIGHT = np.array([0.3, 0.5, 0.81]) / np.linalg.norm([0.3, 0.5, 0.81])
FRONT_LIGHT = np.array([0.0, 0.0, -1.0])  # camera frame: the light at the camera
_MATERIAL_KEYS = {"colour", "texture", "ambient", "diffuse", "specular", "shininess"}


def load_scene(path: str | os.PathLike, light: np.ndarray | None = None) -> Scene:
    """A validated scene from a ``.glb`` model or a ``.json`` scene file; ``light`` (world, toward the light)
    replaces the file's lights."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file", "not found")
    if path.suffix.lower() == ".json":
        scene = _read_scene_json(path)
    elif path.suffix.lower() == ".glb":
        obj, stored = model_object(path)
        # the world's up is the capture's (the file's root rotation turns it to +Y), so views orbit it upright
        up = stored.rotation.T @ np.array([0.0, 1.0, 0.0])
        # a relightable model is lit from its camera by default: a world light behind its surface means nothing
        default = DEFAULT_LIGHT if stored.plane is None else stored.plane.world_light(FRONT_LIGHT)
        scene = Scene((obj,), (DirectionalLight(default),), up=tuple(float(v) for v in up))
    elif path.suffix.lower() in MESH_FILES:
        mesh, texture = _read_mesh(path, path, "file")
        scene = Scene((SceneObject(mesh, material=Material(texture=texture), name=path.name),),
                      (DirectionalLight(DEFAULT_LIGHT),))
    else:
        raise InputError(path, "file", f"expected a .glb model, a .json scene or a mesh ({', '.join(MESH_FILES)})")
    if light is not None:
        scene = replace(scene, lights=(DirectionalLight(np.asarray(light, np.float64)),))
    return scene.validated(path)


def model_object(path: Path, transform: np.ndarray | None = None, stored: StoredModel | None = None
                 ) -> tuple[SceneObject, StoredModel]:
    """The scene object of a Strata ``.glb`` — displaced (``STRATA_displacement``) or dynamic-textured; a
    fixed-camera model (relightable, or a relief) placed on its image plane in the capture's world, then by
    ``transform`` — and what the
    file holds (its root node's rotation, mesh frame → +Y up; the plane); ``stored``: the file, already read."""
    stored = read_any_glb(path) if stored is None else stored
    if stored.plane is not None:
        transform = stored.plane.transform if transform is None else np.asarray(transform) @ stored.plane.transform
    if isinstance(stored.model, DisplacementMap):
        return SceneObject.displaced(stored.model, transform, path.name, stored.appearance), stored
    return SceneObject.dynamic(stored.model, transform, name=path.name), stored


def scene_files(path: str | os.PathLike) -> list[Path]:
    """The files a MODEL argument reads: the file itself and, for a ``.json`` scene, every model, mesh and
    texture it names (unvalidated: :func:`load_scene` reports bad entries). Outputs must stay clear of them."""
    path = Path(path)
    files = [path]
    if path.suffix.lower() != ".json" or not path.is_file():
        return files
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):  # load_scene reports it
        return files
    for entry in doc.get("objects", []) if isinstance(doc, dict) and isinstance(doc.get("objects"), list) else []:
        if not isinstance(entry, dict):
            continue
        material = entry.get("material")
        names = [entry.get("model"), entry.get("mesh"), material.get("texture") if isinstance(material, dict) else None]
        files += [path.parent / name for name in names if isinstance(name, str)]
    return files


def _transform(entry: dict, path: Path, where: str) -> np.ndarray:
    if "transform" in entry:
        return fields.matrix(entry["transform"], path, f"{where}.transform", (4, 4))
    scale = fields.number(entry.get("scale", 1.0), path, f"{where}.scale", positive=True)
    m = np.eye(4)
    m[:3, :3] = scale * Rotation.from_euler(
        "xyz", fields.vector(entry.get("rotate", [0, 0, 0]), path, f"{where}.rotate"), degrees=True).as_matrix()
    m[:3, 3] = fields.vector(entry.get("translate", [0, 0, 0]), path, f"{where}.translate")
    return m


def _texture(file: Path, path: Path, field: str) -> np.ndarray:
    if not file.is_file():
        raise InputError(path, field, f"{file} not found")
    pixels = read_image(file)
    rgb = np.repeat(pixels[..., :1], 3, axis=2) if pixels.shape[2] < 3 else pixels[..., :3]  # grey → RGB
    return srgb_to_linear(rgb / 255.0).astype(np.float32)


def _read_mesh(file: Path, path: Path, field: str) -> tuple[TriangleMesh, np.ndarray | None]:
    loaded = load_trimesh(file, path, field)
    uv = texture_coordinates(loaded)  # glTF's top-left origin, as every texture in a scene is sampled
    image = getattr(getattr(loaded.visual, "material", None), "baseColorTexture", None) or \
        getattr(getattr(loaded.visual, "material", None), "image", None)
    texture = None
    if uv is not None and image is not None:
        check_image_size(image.size, file, "texture")
        texture = srgb_to_linear(np.asarray(image.convert("RGB")) / 255.0).astype(np.float32)
    mesh = TriangleMesh(loaded.vertices, loaded.faces, uv, None).validated(file)
    return mesh, texture


def _material(entry: dict, path: Path, where: str, file_texture: np.ndarray | None) -> Material:
    spec = entry.get("material", {})
    if not isinstance(spec, dict) or set(spec) - _MATERIAL_KEYS:
        raise InputError(path, f"{where}.material", f"expected an object with keys from {sorted(_MATERIAL_KEYS)}")
    values = {key: fields.number(spec[key], path, f"{where}.material.{key}", minimum=0)
              for key in ("ambient", "diffuse", "specular", "shininess") if key in spec}
    if "colour" in spec:
        values["colour"] = tuple(fields.vector(spec["colour"], path, f"{where}.material.colour"))
    texture = file_texture
    if "texture" in spec:
        texture = _texture(path.parent / fields.string(spec["texture"], path, f"{where}.material.texture"), path,
                           f"{where}.material.texture")
    return Material(texture=texture, **values)


def _read_scene_json(path: Path) -> Scene:
    doc = fields.json_object(read_json(path), path, "scene")
    objects = []
    # entries naming one file share its model object: renderers upload it once and draw its objects as instances
    models: dict[Path, StoredModel] = {}
    for i, entry in enumerate(fields.json_list(doc.get("objects", fields.MISSING), path, "objects")):
        where = f"objects[{i}]"
        if not isinstance(entry, dict) or ("model" in entry) == ("mesh" in entry):
            raise InputError(path, where, "each object needs exactly one of \"model\" (.glb) or \"mesh\"")
        transform = _transform(entry, path, where)
        if "model" in entry:
            file = path.parent / fields.string(entry["model"], path, f"{where}.model")
            if not file.is_file():
                raise InputError(path, f"{where}.model", f"{file} not found")
            key = file.resolve()
            obj, models[key] = model_object(file, transform, models.get(key))
            objects.append(obj)
        else:
            file = path.parent / fields.string(entry["mesh"], path, f"{where}.mesh")
            mesh, file_texture = _read_mesh(file, path, f"{where}.mesh")
            objects.append(SceneObject(mesh, transform, _material(entry, path, where, file_texture), name=file.name))
    lights = []
    for j, light in enumerate(fields.json_list(doc.get("lights", [{"direction": DEFAULT_LIGHT.tolist()}]), path,
                                               "lights")):
        light = fields.json_object(light, path, f"lights[{j}]")
        lights.append(DirectionalLight(_unit(light.get("direction", fields.MISSING), path, f"lights[{j}]"),
                                       tuple(fields.vector(light.get("colour", [1, 1, 1]), path,
                                                           f"lights[{j}].colour"))))
    return Scene(tuple(objects), tuple(lights), tuple(fields.vector(doc.get("ambient", [1, 1, 1]), path, "ambient")),
                 tuple(fields.vector(doc.get("background", [0, 0, 0]), path, "background")),
                 tuple(_unit(doc.get("up", [0, 1, 0]), path, "up", "")))


def _unit(value: object, path: Path, where: str, field: str = ".direction") -> np.ndarray:
    d = fields.vector(value, path, f"{where}{field}")
    if not np.linalg.norm(d) > 0:
        raise InputError(path, f"{where}{field}", "must not be zero")
    return d / np.linalg.norm(d)
