"""The model file: one glTF 2.0 binary (.glb) with Strata's dynamic texture as a vendor extension.

Layout (written by hand: the format is a 12-byte header, a JSON chunk and a binary chunk):

* the model's mesh: positions in the model's frame, texture coordinates (glTF's origin is the texture's
  top-left corner, as the photos'), normals when the mesh has them; for a fixed-camera (relighting) model it
  is one quad, the camera's image plane in the surface frame (x right, y up, z toward the viewer);
* the mean texture, sRGB 8-bit PNG, as the material's ``baseColorTexture``, so any glTF viewer shows it;
* ``materials[0].extensions.STRATA_dynamic_texture`` (documented in docs/model_file.md):
  per channel (Y, U, V of linear BT.709 YUV) its size and its planes (mean, then basis images), packed four
  to an RGBA 8-bit PNG, each plane p stored as q = round((p − bias)/scale) + 128 with its own scale and bias;
  and the coefficient LUT (R × R × k, float16, little-endian, over the octahedral map of the sphere or
  hemisphere of directions in the model's frame, toward the light or the viewer) in a buffer view.

A displacement-mapped model (:func:`write_displaced_glb`, thesis §5) stores the base mesh with ``NORMAL``
(the displacement directions) and ``TANGENT``; ``materials[0].extensions.STRATA_displacement`` holds the
height as a 16-bit grey PNG, q = round((d/scale + 1)/2 · 65535), its ``scale``, the model-frame normal map
(8-bit RGB PNG) and the per-triangle (min, max) of d (float32 buffer view); the material's ``normalTexture``
is the same normal map in tangent space, so plain viewers bump-map the base mesh. A dynamic texture over the
same mesh may sit beside it.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError, atomic_path
from strata.core.mesh import TriangleMesh
from strata.model.direction_lut import DirectionLUT
from strata.model.displacement_bake import DisplacementMap, tangent_space_normals, vertex_tangents
from strata.model.dynamic_model import PARAMETERS, DynamicModel, channel_planes
from strata.model.dynamic_texture import ChannelBasis, DynamicTexture, QuantizedBasis, quantize_basis

EXTENSION = "STRATA_dynamic_texture"
CHANNELS = ("Y", "U", "V")
GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942


def _png(pixels: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="PNG")
    return out.getvalue()


class _Builder:
    """Accumulates the binary chunk and the glTF objects that point into it."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []
        self.images: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        entry = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        self.blob += data
        self.views.append(entry)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, component: int, target: int, bounds: bool = False) -> int:
        entry = {"bufferView": self.view(array.tobytes(), target), "componentType": component,
                 "count": len(array), "type": kind}
        if bounds:
            entry["min"], entry["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(entry)
        return len(self.accessors) - 1

    def image(self, pixels: np.ndarray) -> int:
        self.images.append({"bufferView": self.view(_png(pixels)), "mimeType": "image/png"})
        return len(self.images) - 1


def _packed_images(builder: _Builder, planes: np.ndarray) -> tuple[list[int], QuantizedBasis]:
    q = quantize_basis(planes)
    codes = (q.data.astype(np.int16) + 128).astype(np.uint8)
    images = []
    for start in range(0, len(codes), 4):
        group = codes[start:start + 4]
        rgba = np.full((*codes.shape[1:], 4), 128, dtype=np.uint8)
        rgba[..., : len(group)] = np.moveaxis(group, 0, -1)
        images.append(builder.image(rgba))
    return images, q


def _primitive(b: _Builder, mesh: TriangleMesh, tangents: np.ndarray | None = None) -> dict:
    attributes = {"POSITION": b.accessor(mesh.positions.astype(np.float32), "VEC3", 5126, 34962, bounds=True),
                  "TEXCOORD_0": b.accessor(mesh.uvs.astype(np.float32), "VEC2", 5126, 34962)}
    if mesh.normals is not None:
        attributes["NORMAL"] = b.accessor(mesh.normals.astype(np.float32), "VEC3", 5126, 34962)
    if tangents is not None:
        attributes["TANGENT"] = b.accessor(tangents.astype(np.float32), "VEC4", 5126, 34962)
    wide = len(mesh.positions) > 65535
    idx = b.accessor(mesh.faces.reshape(-1).astype(np.uint32 if wide else np.uint16), "SCALAR",
                     5125 if wide else 5123, 34963)
    return {"attributes": attributes, "indices": idx, "material": 0}


def _dynamic_texture(b: _Builder, model: DynamicModel) -> tuple[int, dict]:
    """The mean texture's image index and the STRATA_dynamic_texture extension object."""
    tex = model.texture
    h, w = tex.size
    base = b.image(linear_to_srgb8(tex.reconstruct([np.zeros(len(ch.basis)) for ch in tex.channels])))
    channels = []
    for name, ch, planes in zip(CHANNELS, tex.channels, channel_planes(tex), strict=True):
        images, q = _packed_images(b, planes)
        channels.append({"name": name, "width": int(ch.mean.shape[1]), "height": int(ch.mean.shape[0]),
                         "factor": int(ch.factor), "planes": len(planes), "images": images,
                         "scale": q.scale.tolist(), "bias": q.bias.tolist()})
    extension = {"width": w, "height": h, "parameter": model.parameter, "colorSpace": "linear BT.709 YUV",
                 "channels": channels,
                 "frame": "the mesh's own; directions point from the surface toward the light or the viewer"}
    if model.lut is not None:
        table = model.lut.table.astype("<f2")
        extension["lut"] = {"bufferView": b.view(table.tobytes()), "resolution": int(table.shape[0]),
                            "components": int(table.shape[2]), "componentType": "float16",
                            "domain": model.lut.domain}
    return base, extension


def _write_glb(path: Path, gltf: dict, b: _Builder) -> Path:
    gltf.update({"images": b.images, "bufferViews": b.views, "accessors": b.accessors,
                 "buffers": [{"byteLength": len(b.blob)}]})
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    blob = bytes(b.blob) + b"\0" * (-len(b.blob) % 4)
    total = 12 + 8 + len(text) + 8 + len(blob)
    with atomic_path(path) as tmp:
        tmp.write_bytes(struct.pack("<III", GLB_MAGIC, 2, total) + struct.pack("<II", len(text), JSON_CHUNK) + text
                        + struct.pack("<II", len(blob), BIN_CHUNK) + blob)
    return path


def write_model_glb(path: str | os.PathLike, model: DynamicModel) -> Path:
    """Write ``model`` as a .glb (atomically)."""
    b = _Builder()
    primitive = _primitive(b, model.mesh)
    base, extension = _dynamic_texture(b, model)
    gltf = {
        "asset": {"version": "2.0", "generator": "strata"},
        "extensionsUsed": [EXTENSION],
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": f"dynamic texture ({model.parameter})"}],
        "meshes": [{"primitives": [primitive]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0,
                                                "roughnessFactor": 1.0},
                       "extensions": {EXTENSION: extension}}],
        "textures": [{"source": base, "sampler": 0}], "samplers": [{"magFilter": 9729, "minFilter": 9729}],
    }
    return _write_glb(Path(path), gltf, b)


def _read_glb(path: Path) -> tuple[dict, bytes]:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    if len(data) < 20 or struct.unpack_from("<I", data, 0)[0] != GLB_MAGIC:
        raise InputError(path, "header", "not a glTF binary (.glb) file")
    length, kind = struct.unpack_from("<II", data, 12)
    if kind != JSON_CHUNK or 20 + length > len(data):
        raise InputError(path, "JSON chunk", "missing or truncated")
    try:
        gltf = json.loads(data[20:20 + length])
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(path, "JSON chunk", f"not valid JSON ({e})") from None
    blob = b""
    if 28 + length <= len(data):
        blob_len, _ = struct.unpack_from("<II", data, 20 + length)
        blob = data[28 + length:28 + length + blob_len]
    return gltf, blob


def read_model_glb(path: str | os.PathLike) -> DynamicModel:
    """Read a .glb written by :func:`write_model_glb` back into the (stored) model."""
    path = Path(path)
    gltf, blob = _read_glb(path)
    try:
        ext = gltf["materials"][0]["extensions"][EXTENSION]
    except (KeyError, IndexError, TypeError):
        raise InputError(path, EXTENSION, "the file holds no Strata dynamic texture") from None

    def view(index: int) -> bytes:
        v = gltf["bufferViews"][index]
        return blob[v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]]

    channels = []
    for ch in ext["channels"]:
        codes = np.concatenate([np.moveaxis(np.asarray(Image.open(io.BytesIO(view(gltf["images"][i]["bufferView"])))),
                                            -1, 0) for i in ch["images"]])[: ch["planes"]]
        planes = QuantizedBasis((codes.astype(np.int16) - 128).astype(np.int8), np.asarray(ch["scale"], np.float32),
                                np.asarray(ch["bias"], np.float32)).unpack()
        if planes.shape[1:] != (ch["height"], ch["width"]):
            raise InputError(path, f"{EXTENSION}.channels.{ch['name']}", "plane size disagrees with width/height")
        channels.append(ChannelBasis(planes[0], planes[1:], np.zeros((0, len(planes) - 1), np.float32),
                                     np.zeros(len(planes) - 1, np.float32), ch["factor"]))
    size = (int(ext["height"]), int(ext["width"]))
    lut = None
    if "lut" in ext:
        spec = ext["lut"]
        r, k = spec["resolution"], spec["components"]
        table = np.frombuffer(view(spec["bufferView"]), dtype="<f2").astype(np.float32).reshape(r, r, k)
        lut = DirectionLUT(table, spec["domain"])
    parameter = ext.get("parameter", "light")
    if parameter not in PARAMETERS:
        raise InputError(path, f"{EXTENSION}.parameter", f"expected one of {PARAMETERS}, got {parameter!r}")
    return DynamicModel(_read_mesh(path, gltf, view), DynamicTexture(tuple(channels), size), lut, parameter)


_COMPONENTS = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _read_mesh(path: Path, gltf: dict, view: Callable[[int], bytes]) -> TriangleMesh:
    """The first primitive's positions, texture coordinates, normals and indices (tightly packed accessors)."""
    primitive = gltf["meshes"][0]["primitives"][0]

    def accessor(index: int, field: str) -> np.ndarray:
        a = gltf["accessors"][index]
        try:
            data = np.frombuffer(view(a["bufferView"]), dtype=_COMPONENTS[a["componentType"]],
                                 count=a["count"] * _WIDTH[a["type"]], offset=a.get("byteOffset", 0))
        except (KeyError, ValueError):
            raise InputError(path, field, "unreadable accessor (unsupported type or truncated buffer)") from None
        return data.reshape(a["count"], -1)

    attributes = primitive["attributes"]
    if "TEXCOORD_0" not in attributes:
        raise InputError(path, "TEXCOORD_0", "the mesh has no texture coordinates")
    normals = accessor(attributes["NORMAL"], "NORMAL") if "NORMAL" in attributes else None
    return TriangleMesh(accessor(attributes["POSITION"], "POSITION"), accessor(primitive["indices"], "indices")
                        .reshape(-1, 3), accessor(attributes["TEXCOORD_0"], "TEXCOORD_0"), normals).validated(path)


DISPLACEMENT = "STRATA_displacement"


def write_displaced_glb(path: str | os.PathLike, dmap: DisplacementMap, appearance: DynamicModel | None = None) -> Path:
    """Write the base mesh (with ``NORMAL`` and ``TANGENT``), its displacement map and normal maps, and
    optionally a dynamic texture over the same mesh, as one .glb (atomically)."""
    path = Path(path)
    mesh = dmap.base
    if appearance is not None and (appearance.mesh.faces.shape != mesh.faces.shape or appearance.mesh.uvs is None
                                   or appearance.mesh.uvs.shape != mesh.uvs.shape
                                   or not np.allclose(appearance.mesh.uvs, mesh.uvs, atol=1e-6)):
        raise InputError("appearance", "mesh", "the dynamic texture's mesh is not the displacement's base mesh "
                         "(its faces or texture coordinates differ)")
    b = _Builder()
    primitive = _primitive(b, mesh, vertex_tangents(mesh))
    extensions, used, textures = {}, [DISPLACEMENT], []
    material = {"pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0}}
    if appearance is not None:
        base_image, extensions[EXTENSION] = _dynamic_texture(b, appearance)
        textures.append({"source": base_image, "sampler": 0})
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": len(textures) - 1}
        used.insert(0, EXTENSION)
    scale = dmap.scale
    q = np.rint((dmap.height.astype(np.float64) / max(scale, 1e-30) + 1.0) / 2.0 * 65535.0)
    q = q.clip(0, 65535).astype(np.uint16)
    height_image = b.image(q)
    model_normals = b.image(np.rint((dmap.normals + 1.0) / 2.0 * 255.0).clip(0, 255).astype(np.uint8))
    textures.append({"source": b.image(np.rint((tangent_space_normals(dmap) + 1.0) / 2.0 * 255.0).clip(0, 255)
                                       .astype(np.uint8)), "sampler": 0})
    material["normalTexture"] = {"index": len(textures) - 1}
    h, w = dmap.size
    extensions[DISPLACEMENT] = {
        "width": w, "height": h, "scale": scale, "image": height_image,
        "encoding": "d = (2 q / 65535 - 1) * scale, q the 16-bit grey value; S = P + d N",
        "direction": "N = the barycentric blend of the vertex NORMALs, not renormalized",
        "normalImage": model_normals,
        "normalEncoding": "n = 2 c / 255 - 1 per RGB channel, unit normals in the mesh's frame",
        "faceRange": {"bufferView": b.view(dmap.face_range.astype("<f4").tobytes()), "count": len(dmap.face_range),
                      "componentType": "float32", "layout": "(min d, max d) per triangle"},
        "hitFraction": dmap.hit_fraction,
    }
    material["extensions"] = extensions
    gltf = {
        "asset": {"version": "2.0", "generator": "strata"}, "extensionsUsed": used,
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "displacement-mapped base mesh"}],
        "meshes": [{"primitives": [primitive]}], "materials": [material],
        "textures": textures, "samplers": [{"magFilter": 9729, "minFilter": 9729}],
    }
    return _write_glb(path, gltf, b)


def read_displaced_glb(path: str | os.PathLike) -> DisplacementMap:
    """Read the displacement map of a .glb written by :func:`write_displaced_glb`."""
    path = Path(path)
    gltf, blob = _read_glb(path)
    try:
        ext = gltf["materials"][0]["extensions"][DISPLACEMENT]
    except (KeyError, IndexError, TypeError):
        raise InputError(path, DISPLACEMENT, "the file holds no Strata displacement map") from None

    def view(index: int) -> bytes:
        v = gltf["bufferViews"][index]
        return blob[v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]]

    def image(index: int) -> np.ndarray:
        try:
            return np.asarray(Image.open(io.BytesIO(view(gltf["images"][index]["bufferView"]))))
        except (KeyError, IndexError, OSError) as e:
            raise InputError(path, f"{DISPLACEMENT}.images[{index}]", f"unreadable image ({e})") from None

    mesh = _read_mesh(path, gltf, view)
    if mesh.normals is None:
        raise InputError(path, "NORMAL", "the base mesh has no normals (the displacement directions)")
    size = (int(ext["height"]), int(ext["width"]))
    q = image(ext["image"])
    normals = image(ext["normalImage"])
    if q.shape != size or normals.shape != (*size, 3):
        raise InputError(path, DISPLACEMENT, f"image sizes {q.shape}, {normals.shape} disagree with {size}")
    height = ((2.0 * q.astype(np.float64) / 65535.0 - 1.0) * float(ext["scale"])).astype(np.float32)
    spec = ext["faceRange"]
    face_range = np.frombuffer(view(spec["bufferView"]), dtype="<f4").astype(np.float32)
    if face_range.size != 2 * len(mesh.faces):
        raise InputError(path, f"{DISPLACEMENT}.faceRange", f"{face_range.size} values for {len(mesh.faces)} faces")
    n = normals.astype(np.float32) * (2.0 / 255.0) - 1.0
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return DisplacementMap(mesh, height, n.astype(np.float32), face_range.reshape(-1, 2),
                           float(ext.get("hitFraction", 1.0)))
