"""The glTF 2.0 binary container (.glb): writes and reads its chunks, the one buffer, buffer views, accessors,
PNG images and the triangle-mesh primitive. Knows nothing of Strata's extensions (``dynamic_texture_ext``,
``displacement_ext``); :mod:`strata.exchange.model_file` puts the pieces together.

**Writing** (:class:`GlbBuilder`, :func:`mesh_primitive`, :func:`write_glb`): a 12-byte header (magic, version 2,
total length), a JSON chunk space-padded to 4 bytes and a BIN chunk zero-padded to 4 bytes. The BIN chunk is
buffer 0; every buffer view starts in it on a 4-byte boundary; accessors are tightly packed; images are PNG.
The mesh primitive has ``POSITION`` (float32 VEC3, with min/max), ``TEXCOORD_0`` (float32 VEC2; glTF's origin is
the texture's top-left corner), ``NORMAL`` and ``TANGENT`` when given, and uint16 indices (uint32 above 65535
vertices).

**Reading** (:func:`read_glb` → :class:`GlbFile`) trusts nothing in the file. Before anything is sliced,
allocated or decoded it checks: the file's size against what a .glb can be, the header's length against the
file's, each chunk's length against the bytes that follow it; each buffer view's offset and length against
the buffer, the buffer's length against the BIN chunk; each accessor's type, component type and count, and
its byte range against its view; each image's PNG header (size, bit depth, colour type) against what the
caller expects and against :data:`MAX_PIXELS`, before decoding it; floats read from accessors are finite and
vertex indices name vertices. Every JSON field is type-checked (:mod:`strata.core.json_node`). Any failure
is an :class:`~strata.core.errors.InputError` naming the file and the JSON path of the field. Only what a
Strata model uses is supported: buffer 0 in the BIN chunk (no external ``uri``), no sparse or normalized
accessors, no byte strides, triangles.
"""

from __future__ import annotations

import io
import json
import os
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from strata.core.errors import InputError
from strata.core.json_node import JsonNode
from strata.core.mesh import TriangleMesh
from strata.core.outputs import atomic_path

GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
MAX_FILE_BYTES = 2**32 - 1  # the header's length is a uint32
# Largest image a model may hold, in pixels (11 585² ≈ 134 M). Pillow refuses images beyond 2 × 89.5 M pixels
# as decompression bombs, so a larger bound would only change whose error is seen.
MAX_PIXELS = 2**27
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_KINDS = {(8, 0): "8-bit grey", (16, 0): "16-bit grey", (8, 2): "8-bit RGB", (16, 2): "16-bit RGB",
             (8, 6): "8-bit RGBA", (16, 6): "16-bit RGBA", (8, 4): "8-bit grey + alpha", (8, 3): "palette"}
FLOAT, UINT8, UINT16, UINT32 = 5126, 5121, 5123, 5125
COMPONENT_DTYPES = {UINT8: np.dtype("u1"), UINT16: np.dtype("<u2"), UINT32: np.dtype("<u4"), FLOAT: np.dtype("<f4")}
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
TRIANGLES = 4


# ------------------------------------------------------------------------------------------------ writing


def png_bytes(pixels: np.ndarray) -> bytes:
    """``pixels`` (uint8 H×W×C or uint16 H×W) as a PNG file's bytes."""
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="PNG")
    return out.getvalue()


class GlbBuilder:
    """Accumulates the binary chunk and the glTF objects that point into it."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []
        self.images: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        """Append ``data`` as a buffer view (4-byte aligned); its index."""
        self.blob += b"\0" * (-len(self.blob) % 4)
        entry = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        self.blob += data
        self.views.append(entry)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, component: int, target: int, bounds: bool = False) -> int:
        """Append ``array`` (rows of ``kind``) as a tightly packed accessor over a view of its own; its index."""
        entry = {"bufferView": self.view(array.tobytes(), target), "componentType": component,
                 "count": len(array), "type": kind}
        if bounds:
            entry["min"], entry["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(entry)
        return len(self.accessors) - 1

    def image(self, pixels: np.ndarray) -> int:
        """Append ``pixels`` as a PNG image; its index into ``images``."""
        self.images.append({"bufferView": self.view(png_bytes(pixels)), "mimeType": "image/png"})
        return len(self.images) - 1


def mesh_primitive(b: GlbBuilder, mesh: TriangleMesh, tangents: np.ndarray | None = None) -> dict:
    """The glTF primitive of ``mesh`` (with ``tangents`` as ``TANGENT``), its accessors appended to ``b``."""
    attributes = {"POSITION": b.accessor(mesh.positions.astype(np.float32), "VEC3", FLOAT, ARRAY_BUFFER, bounds=True),
                  "TEXCOORD_0": b.accessor(mesh.uvs.astype(np.float32), "VEC2", FLOAT, ARRAY_BUFFER)}
    if mesh.normals is not None:
        attributes["NORMAL"] = b.accessor(mesh.normals.astype(np.float32), "VEC3", FLOAT, ARRAY_BUFFER)
    if tangents is not None:
        attributes["TANGENT"] = b.accessor(tangents.astype(np.float32), "VEC4", FLOAT, ARRAY_BUFFER)
    wide = len(mesh.positions) > 65535
    idx = b.accessor(mesh.faces.reshape(-1).astype(np.uint32 if wide else np.uint16), "SCALAR",
                     UINT32 if wide else UINT16, ELEMENT_ARRAY_BUFFER)
    return {"attributes": attributes, "indices": idx, "material": 0}


def write_glb(path: Path, gltf: dict, b: GlbBuilder) -> Path:
    """Write ``gltf`` (to which the builder's images, views, accessors and buffer are added) and the builder's
    binary chunk as one .glb at ``path`` (atomically)."""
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


# ------------------------------------------------------------------------------------------------ reading


def one_line(e: BaseException) -> str:
    """An exception's message as one short line."""
    return " ".join(str(e).split())[:200]


@dataclass(frozen=True)
class BufferView:
    """The bytes of buffer view ``index``."""

    index: int
    data: memoryview

    @property
    def path(self) -> str:
        return f"bufferViews[{self.index}]"


class GlbFile:
    """A parsed .glb: the JSON document as a :class:`JsonNode` and the BIN chunk, with validated access to
    buffer views, accessors, PNG images, the first mesh primitive and material extensions."""

    def __init__(self, path: Path, gltf: dict, blob: memoryview) -> None:
        self.path = path
        self.root = JsonNode(gltf, "", path)
        self.blob = blob
        self._buffer_length: int | None = None

    def error(self, field: str, message: str) -> InputError:
        return InputError(self.path, field, message)

    def _list(self, name: str) -> list[JsonNode]:
        node = self.root.member(name)
        return node.items() if node.present else []

    def buffer_length(self) -> int:
        """``buffers[0].byteLength``, checked against the BIN chunk."""
        if self._buffer_length is None:
            buffers = self.root.member("buffers").items(min_length=1)
            buffer = buffers[0]
            if buffer.has("uri"):
                raise buffer.error("an external buffer (uri); a model keeps its data in the .glb's BIN chunk")
            self._buffer_length = buffer.member("byteLength").integer(
                0, len(self.blob), note=f" (the BIN chunk holds {len(self.blob)} bytes)")
        return self._buffer_length

    def buffer_view(self, ref: JsonNode) -> BufferView:
        """The view that ``ref`` (a node holding an index into ``bufferViews``) names, range-checked."""
        views = self._list("bufferViews")
        i = ref.index(len(views), "bufferViews")
        v = views[i]
        v.object()
        v.member("buffer").integer(0, 0, note=" (buffer 0, the BIN chunk, is the only one)")
        size = self.buffer_length()
        offset = v.member("byteOffset").integer(0, size, default=0, note=f" (buffers[0] holds {size} bytes)")
        length = v.member("byteLength").integer(
            0, size - offset, note=f" (buffers[0] holds {size} bytes, the view starts at {offset})")
        if v.has("byteStride"):
            raise v.member("byteStride").error("strided buffer views are not supported (accessors are packed)")
        return BufferView(i, self.blob[offset:offset + length])

    def accessor(self, ref: JsonNode, types: tuple[str, ...], components: tuple[int, ...]) -> tuple[np.ndarray, str]:
        """The (count, width) array of the accessor ``ref`` names, and the accessor's path; its ``type`` must be
        one of ``types``, its ``componentType`` one of ``components``; floats must be finite."""
        accessors = self._list("accessors")
        i = ref.index(len(accessors), "accessors")
        a = accessors[i]
        a.object()
        where = a.path
        for unsupported in ("sparse", "normalized"):
            if a.has(unsupported) and a.member(unsupported).value is not False:
                raise a.member(unsupported).error(f"{unsupported} accessors are not supported")
        kind = a.member("type").string(types)
        component = a.member("componentType").integer()
        if component not in components:
            raise a.member("componentType").error(
                f"expected one of {', '.join(map(str, components))} for {ref.path}, got {component}")
        count = a.member("count").integer(1, MAX_FILE_BYTES)
        view = self.buffer_view(a.member("bufferView"))
        offset = a.member("byteOffset").integer(0, len(view.data), default=0,
                                                note=f" ({view.path} holds {len(view.data)} bytes)")
        dtype, width = COMPONENT_DTYPES[component], TYPE_WIDTHS[kind]
        need = count * width * dtype.itemsize
        if offset + need > len(view.data):
            raise a.member("count").error(f"{count} × {kind} of {dtype.name} need {need} bytes from offset {offset}, "
                                          f"{view.path} holds {len(view.data)}")
        data = np.frombuffer(view.data, dtype=dtype, count=count * width, offset=offset).reshape(count, width)
        if dtype.kind == "f" and not np.isfinite(data).all():
            raise self.error(where, "holds non-finite values (NaN or infinity)")
        return data, where

    def png(self, ref: JsonNode, size: tuple[int, int], depth: int, colour: int, what: str) -> np.ndarray:
        """The PNG image ``ref`` (an index into ``images``) names, decoded: it must be ``size`` = (H, W) pixels
        of bit ``depth`` and PNG ``colour`` type (0 grey, 2 RGB, 6 RGBA), as its header says before decoding.
        uint8 or uint16, H×W (grey) or H×W×C."""
        images = self._list("images")
        i = ref.index(len(images), "images")
        img = images[i]
        img.object()
        where = img.path
        if img.has("uri"):
            raise img.member("uri").error("external images are not supported (a model keeps them in its BIN chunk)")
        img.member("mimeType").string(("image/png",), default="image/png")
        data = self.buffer_view(img.member("bufferView")).data
        if len(data) < 33 or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
            raise self.error(where, "not a PNG image (no PNG signature and header)")
        w, h, bits, kind = struct.unpack(">IIBB", data[16:26])
        if w * h > MAX_PIXELS:
            raise self.error(where, f"{w}×{h} = {w * h} pixels, more than the {MAX_PIXELS} an image may hold")
        if (h, w) != tuple(size):
            raise self.error(where, f"{w}×{h} pixels, {what} needs {size[1]}×{size[0]}")
        if (bits, kind) != (depth, colour):
            found = PNG_KINDS.get((bits, kind), f"bit depth {bits}, colour type {kind}")
            raise self.error(where, f"the PNG is {found}, {what} needs {PNG_KINDS[(depth, colour)]}")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked above
                with Image.open(io.BytesIO(data)) as im:
                    im.load()
                    pixels = np.asarray(im)
        except Exception as e:  # Pillow raises many types on damaged data (OSError, SyntaxError, ValueError, …)
            raise self.error(where, f"unreadable PNG ({type(e).__name__}: {one_line(e)})") from None
        channels = {0: (), 2: (3,), 6: (4,)}[colour]
        dtype = np.uint16 if depth == 16 else np.uint8
        if pixels.shape != (*size, *channels) or pixels.dtype != dtype:
            raise self.error(where, f"decoded as {pixels.dtype} {pixels.shape}, expected {np.dtype(dtype)} "
                             f"{(*size, *channels)}")
        return pixels

    def mesh(self) -> TriangleMesh:
        """The first primitive of the first mesh: positions, texture coordinates, normals when present and
        triangle indices (all validated)."""
        primitive = self.root.member("meshes").items(min_length=1)[0].member("primitives").items(min_length=1)[0]
        primitive.object()
        if primitive.has("mode"):
            primitive.member("mode").integer(TRIANGLES, TRIANGLES, note=" (only triangles are supported)")
        attributes = primitive.member("attributes")
        attributes.object()
        for name in ("POSITION", "TEXCOORD_0"):
            if not attributes.has(name):
                what = "vertex positions" if name == "POSITION" else "texture coordinates"
                raise attributes.member(name).error(f"the mesh has no {what}")
        positions, _ = self.accessor(attributes.member("POSITION"), ("VEC3",), (FLOAT,))
        n = len(positions)
        uvs, uv_at = self.accessor(attributes.member("TEXCOORD_0"), ("VEC2",), (FLOAT,))
        normals, normal_at = (self.accessor(attributes.member("NORMAL"), ("VEC3",), (FLOAT,))
                              if attributes.has("NORMAL") else (None, ""))
        for array, at, name in ((uvs, uv_at, "TEXCOORD_0"), (normals, normal_at, "NORMAL")):
            if array is not None and len(array) != n:
                raise self.error(f"{at}.count", f"{name} has {len(array)} entries, POSITION {n}")
        if not primitive.has("indices"):
            raise primitive.member("indices").error("the mesh has no indices (only indexed triangles are supported)")
        indices, idx_at = self.accessor(primitive.member("indices"), ("SCALAR",), (UINT8, UINT16, UINT32))
        if len(indices) % 3:
            raise self.error(f"{idx_at}.count", f"{len(indices)} indices do not make whole triangles")
        top = int(indices.max())
        if top >= n:
            raise self.error(idx_at, f"vertex index {top} outside 0..{n - 1}")
        return TriangleMesh(positions, indices.reshape(-1, 3), uvs, normals).validated(self.path)

    def material_extension(self, name: str, absent: str) -> JsonNode:
        """``materials[0].extensions[name]`` (an object), or InputError saying ``absent``."""
        field = f"materials[0].extensions.{name}"
        try:
            ext = self.root.object()["materials"][0]["extensions"][name]
        except (KeyError, IndexError, TypeError):
            raise self.error(field, absent) from None
        node = JsonNode(ext, field, self.path)
        node.object()
        return node


def image_size(node: JsonNode) -> tuple[int, int]:
    """(height, width) from the ``width`` and ``height`` members of the object ``node``: integers ≥ 1, at most
    :data:`MAX_PIXELS` pixels in all."""
    w = node.member("width").integer(1, MAX_PIXELS)
    h = node.member("height").integer(1, MAX_PIXELS)
    if w * h > MAX_PIXELS:
        raise node.member("width").error(f"{w}×{h} = {w * h} texels, more than the {MAX_PIXELS} an image may hold")
    return h, w


def read_glb(path: str | os.PathLike) -> GlbFile:
    """The .glb at ``path``, its header and chunks checked (see the module docstring)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(path, "file", f"{size} bytes, more than a .glb can hold ({MAX_FILE_BYTES})")
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    except OSError as e:
        raise InputError(path, "file", f"cannot be read ({e.strerror or e})") from None
    if len(data) < 12 or struct.unpack_from("<I", data, 0)[0] != GLB_MAGIC:
        raise InputError(path, "header", "not a glTF binary (.glb) file")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise InputError(path, "header.version", f"expected glTF version 2, got {version}")
    if length != len(data):
        raise InputError(path, "header.length", f"says {length} bytes, the file has {len(data)}")
    if len(data) < 20:
        raise InputError(path, "JSON chunk", "missing (the file ends after its header)")
    json_length, kind = struct.unpack_from("<II", data, 12)
    if kind != JSON_CHUNK:
        raise InputError(path, "JSON chunk", f"missing: the first chunk's type is 0x{kind:08x}")
    if json_length > len(data) - 20:
        raise InputError(path, "JSON chunk.length", f"{json_length} bytes, but only {len(data) - 20} follow")
    try:
        gltf = json.loads(data[20:20 + json_length])
    except (UnicodeDecodeError, ValueError, RecursionError) as e:  # ValueError: JSONDecodeError, huge integers
        raise InputError(path, "JSON chunk", f"not valid JSON ({type(e).__name__}: {one_line(e)})") from None
    if not isinstance(gltf, dict):
        raise InputError(path, "JSON chunk", "expected a JSON object (the glTF document)")
    blob = memoryview(b"")
    start = 20 + json_length
    if start < len(data):
        if len(data) - start < 8:
            raise InputError(path, "BIN chunk", f"truncated: {len(data) - start} bytes where its 8-byte header goes")
        blob_length, kind = struct.unpack_from("<II", data, start)
        if kind != BIN_CHUNK:
            raise InputError(path, "BIN chunk", f"expected the BIN chunk after the JSON chunk, got type 0x{kind:08x}")
        if blob_length > len(data) - start - 8:
            raise InputError(path, "BIN chunk.length", f"{blob_length} bytes, but only {len(data) - start - 8} follow")
        blob = memoryview(data)[start + 8:start + 8 + blob_length]
    return GlbFile(path, gltf, blob)
