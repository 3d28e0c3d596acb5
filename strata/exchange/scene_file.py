"""Scene files: several models and ordinary meshes placed with transforms, and the lights (JSON).

Accepted wherever a MODEL is (``strata render``, ``strata view``): a ``.glb`` model file is a scene of that
one model at the origin, a mesh file (PLY, OBJ, STL, OFF) one ordinary mesh; a ``.json`` file is read as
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
converted to linear). Without ``lights`` a scene gets one light from the default direction. ``up`` is the
world's up axis, which framing and orbiting cameras keep upright (default +y).
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.images import read_image
from strata.core.jsonio import read_json
from strata.core.mesh import TriangleMesh
from strata.exchange.glb import read_model_glb
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject

MESH_FILES = (".ply", ".obj", ".stl", ".off")
DEFAULT_LIGHT = np.array([0.3, 0.5, 0.81]) / np.linalg.norm([0.3, 0.5, 0.81])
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
        scene = Scene((SceneObject.dynamic(read_model_glb(path), name=path.name),), (DirectionalLight(DEFAULT_LIGHT),))
    elif path.suffix.lower() in MESH_FILES:
        mesh, texture = _read_mesh(path, path, "mesh")
        scene = Scene((SceneObject(mesh, material=Material(texture=texture), name=path.name),),
                      (DirectionalLight(DEFAULT_LIGHT),))
    else:
        raise InputError(path, "file", f"expected a .glb model, a .json scene or a mesh ({', '.join(MESH_FILES)})")
    if light is not None:
        scene = replace(scene, lights=(DirectionalLight(np.asarray(light, np.float64)),))
    return scene.validated(path)


def _vector(value: object, path: Path, field: str, size: int = 3) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (size,) or not np.isfinite(a).all():
        raise InputError(path, field, f"expected {size} finite numbers, got {value!r}")
    return a


def _transform(entry: dict, path: Path, where: str) -> np.ndarray:
    if "transform" in entry:
        m = np.asarray(entry["transform"], dtype=np.float64) if isinstance(entry["transform"], list) else np.zeros(0)
        if m.shape != (4, 4):
            raise InputError(path, f"{where}.transform", "expected a 4×4 matrix (list of 4 rows)")
        return m
    scale = entry.get("scale", 1.0)
    if not isinstance(scale, int | float) or not scale > 0:
        raise InputError(path, f"{where}.scale", f"expected a positive number, got {scale!r}")
    m = np.eye(4)
    m[:3, :3] = scale * Rotation.from_euler("xyz", _vector(entry.get("rotate", [0, 0, 0]), path, f"{where}.rotate"),
                                            degrees=True).as_matrix()
    m[:3, 3] = _vector(entry.get("translate", [0, 0, 0]), path, f"{where}.translate")
    return m


def _texture(file: Path, path: Path, field: str) -> np.ndarray:
    if not file.is_file():
        raise InputError(path, field, f"{file} not found")
    pixels = read_image(file)
    rgb = np.repeat(pixels[..., :1], 3, axis=2) if pixels.shape[2] < 3 else pixels[..., :3]  # grey → RGB
    return srgb_to_linear(rgb / 255.0).astype(np.float32)


def _read_mesh(file: Path, path: Path, where: str) -> tuple[TriangleMesh, np.ndarray | None]:
    if not file.is_file():
        raise InputError(path, f"{where}.mesh", f"{file} not found")
    try:
        loaded = trimesh.load(file, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise InputError(file, "mesh", f"unreadable ({exc})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(file, "mesh", "holds no triangles")
    uv = getattr(loaded.visual, "uv", None)
    image = getattr(getattr(loaded.visual, "material", None), "baseColorTexture", None) or \
        getattr(getattr(loaded.visual, "material", None), "image", None)
    texture = None
    if uv is not None and image is not None:
        texture = srgb_to_linear(np.asarray(image.convert("RGB")) / 255.0).astype(np.float32)
    mesh = TriangleMesh(loaded.vertices, loaded.faces, uv, None).validated(file)
    return mesh, texture


def _material(entry: dict, path: Path, where: str, file_texture: np.ndarray | None) -> Material:
    spec = entry.get("material", {})
    if not isinstance(spec, dict) or set(spec) - _MATERIAL_KEYS:
        raise InputError(path, f"{where}.material", f"expected an object with keys from {sorted(_MATERIAL_KEYS)}")
    values = {}
    for key in ("ambient", "diffuse", "specular", "shininess"):
        if key in spec:
            v = spec[key]
            if not isinstance(v, int | float) or isinstance(v, bool) or not np.isfinite(v) or v < 0:
                raise InputError(path, f"{where}.material.{key}", f"expected a number ≥ 0, got {v!r}")
            values[key] = float(v)
    if "colour" in spec:
        values["colour"] = tuple(_vector(spec["colour"], path, f"{where}.material.colour"))
    texture = file_texture
    if "texture" in spec:
        texture = _texture(path.parent / str(spec["texture"]), path, f"{where}.material.texture")
    return Material(texture=texture, **values)


def _read_scene_json(path: Path) -> Scene:
    doc = read_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("objects"), list):
        raise InputError(path, "objects", "expected a JSON object with an \"objects\" list")
    objects = []
    for i, entry in enumerate(doc["objects"]):
        where = f"objects[{i}]"
        if not isinstance(entry, dict) or ("model" in entry) == ("mesh" in entry):
            raise InputError(path, where, "each object needs exactly one of \"model\" (.glb) or \"mesh\"")
        transform = _transform(entry, path, where)
        if "model" in entry:
            file = path.parent / str(entry["model"])
            if not file.is_file():
                raise InputError(path, f"{where}.model", f"{file} not found")
            objects.append(SceneObject.dynamic(read_model_glb(file), transform, name=file.name))
        else:
            file = path.parent / str(entry["mesh"])
            mesh, file_texture = _read_mesh(file, path, where)
            objects.append(SceneObject(mesh, transform, _material(entry, path, where, file_texture), name=file.name))
    lights = tuple(
        DirectionalLight(_unit(light.get("direction") if isinstance(light, dict) else None, path, f"lights[{j}]"),
                         tuple(_vector(light.get("colour", [1, 1, 1]), path, f"lights[{j}].colour")))
        for j, light in enumerate(doc.get("lights", [{"direction": DEFAULT_LIGHT.tolist()}])))
    return Scene(tuple(objects), lights, tuple(_vector(doc.get("ambient", [1, 1, 1]), path, "ambient")),
                 tuple(_vector(doc.get("background", [0, 0, 0]), path, "background")),
                 tuple(_unit(doc.get("up", [0, 1, 0]), path, "up", "")))


def _unit(value: object, path: Path, where: str, field: str = ".direction") -> np.ndarray:
    d = _vector(value, path, f"{where}{field}")
    if not np.linalg.norm(d) > 0:
        raise InputError(path, f"{where}{field}", "must not be zero")
    return d / np.linalg.norm(d)
