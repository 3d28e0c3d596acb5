"""Reading the parts of a Strata ``.glb`` that Blender's glTF importer leaves alone (docs/model_file.md).

A ``.glb`` is a 12-byte header (magic ``glTF``, version 2, length), then chunks of (length, type, bytes): the
JSON chunk and the BIN chunk. A buffer view is a byte range of BIN; the extension's planes are PNG images in
buffer views, its coefficient table a view of R·R·k little-endian float16 values. Runs inside Blender: only the
standard library and numpy. The file was validated by ``strata`` when the CLI is used; here each step that can
fail says which file and field in one :class:`StrataFileError` line.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

EXTENSION = "STRATA_dynamic_texture"
DISPLACEMENT = "STRATA_displacement"


class StrataFileError(ValueError):
    """A file that is not a Strata model: the message names the file and the field."""


@dataclass(frozen=True)
class Glb:
    path: Path
    json: dict
    bin: bytes

    def fail(self, field: str, message: str) -> StrataFileError:
        return StrataFileError(f"{self.path}: {field}: {message}")

    def view_bytes(self, index: int) -> bytes:
        view = self.json["bufferViews"][index]
        start = view.get("byteOffset", 0)
        end = start + view["byteLength"]
        if end > len(self.bin):
            raise self.fail(f"bufferViews[{index}]", "outside the BIN chunk")
        return self.bin[start:end]

    def image_bytes(self, index: int) -> bytes:
        image = self.json["images"][index]
        if "bufferView" not in image:
            raise self.fail(f"images[{index}]", "expected an embedded image (bufferView)")
        return self.view_bytes(image["bufferView"])

    @property
    def material_extensions(self) -> dict:
        materials = self.json.get("materials") or [{}]
        return materials[0].get("extensions", {})

    def node_matrix(self, index: int) -> np.ndarray:
        """The 4×4 local transform of ``nodes[index]``: ``matrix`` (column-major) or T·R·S."""
        node = self.json["nodes"][index]
        if "matrix" in node:
            return np.array(node["matrix"], np.float64).reshape(4, 4).T
        x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
        rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                             [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                             [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        m = np.eye(4)
        m[:3, :3] = rotation * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)
        m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
        return m


def read_glb(path: str | Path) -> Glb:
    """The JSON and BIN chunks of a binary glTF file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StrataFileError(f"{path}: file: cannot read ({exc.strerror})") from None
    if len(data) < 20 or data[:4] != b"glTF":
        raise StrataFileError(f"{path}: header: not a binary glTF file")
    chunks: dict[bytes, bytes] = {}
    offset = 12
    while offset + 8 <= len(data):
        length, kind = struct.unpack_from("<I4s", data, offset)
        chunks.setdefault(kind, data[offset + 8:offset + 8 + length])
        offset += 8 + length
    try:
        document = json.loads(chunks[b"JSON"])
    except (KeyError, ValueError):
        raise StrataFileError(f"{path}: JSON chunk: missing or not JSON") from None
    return Glb(path, document, chunks.get(b"BIN\0", b""))


@dataclass(frozen=True)
class Channel:
    """One of Y, U, V: ``planes`` values p = scale·(q − 128) + bias from 8-bit q, four per RGBA ``images``."""
    name: str
    width: int
    height: int
    factor: int
    planes: int
    images: tuple[bytes, ...]  # PNG files
    scale: tuple[float, ...]
    bias: tuple[float, ...]


@dataclass(frozen=True)
class DynamicTexture:
    width: int
    height: int
    parameter: str  # "view" or "light"
    channels: tuple[Channel, ...]
    lut: np.ndarray | None  # (R, R, k) float32, indexed [i along u, j along v, coefficient]
    domain: str  # "sphere" or "hemisphere"


def read_dynamic_texture(glb: Glb) -> DynamicTexture:
    """The ``STRATA_dynamic_texture`` of ``materials[0]``, its PNGs still encoded."""
    ext = glb.material_extensions.get(EXTENSION)
    if ext is None:
        raise glb.fail(f"materials[0].extensions.{EXTENSION}", "missing: not a Strata dynamic-texture model")
    channels = tuple(Channel(c["name"], c["width"], c["height"], c["factor"], c["planes"],
                             tuple(glb.image_bytes(i) for i in c["images"]), tuple(c["scale"]), tuple(c["bias"]))
                     for c in ext["channels"])
    lut, domain = None, "sphere"
    if "lut" in ext:
        info = ext["lut"]
        r, k = info["resolution"], info["components"]
        lut = np.frombuffer(glb.view_bytes(info["bufferView"]), "<f2").astype(np.float32).reshape(r, r, k)
        domain = info["domain"]
    return DynamicTexture(ext["width"], ext["height"], ext["parameter"], channels, lut, domain)


def padded_sphere_table(table: np.ndarray) -> np.ndarray:
    """The (R + 2)² table with a one-texel border copied from across the sphere map's fold.

    The octahedral sphere map's border wraps: (1, v) and (1, −v) are one direction, so texel column R is column
    R − 1 with j mirrored (j → R − 1 − j), column −1 is column 0 mirrored, likewise for rows; the corners follow
    from applying both folds. Bilinear look-ups in the padded table then need no wrap (the same table as
    ``strata.model.direction_lut.padded_sphere_table``, which the tests compare).
    """
    r = table.shape[0]
    i, j = np.meshgrid(np.arange(-1, r + 1), np.arange(-1, r + 1), indexing="ij")
    out = (i < 0) | (i >= r)
    i = np.where(i < 0, -1 - i, np.where(i >= r, 2 * r - 1 - i, i))
    j = np.where(out, r - 1 - j, j)
    out = (j < 0) | (j >= r)
    j = np.where(j < 0, -1 - j, np.where(j >= r, 2 * r - 1 - j, j))
    i = np.where(out, r - 1 - i, i)
    return table[i, j]


@dataclass(frozen=True)
class Displacement:
    """``STRATA_displacement``: the height PNG (16-bit grey q, d = (2q/65535 − 1)·scale) and the model-frame
    normal PNG (8-bit RGB c, n = 2c/255 − 1), both still encoded, over a map of width × height texels."""
    width: int
    height: int
    scale: float
    height_image: bytes
    normal_image: bytes


def read_displacement(glb: Glb) -> Displacement | None:
    """The ``STRATA_displacement`` of ``materials[0]``, or None when the file has none."""
    ext = glb.material_extensions.get(DISPLACEMENT)
    if ext is None:
        return None
    try:
        return Displacement(int(ext["width"]), int(ext["height"]), float(ext["scale"]),
                            glb.image_bytes(ext["image"]), glb.image_bytes(ext["normalImage"]))
    except (KeyError, TypeError, IndexError, ValueError):
        raise glb.fail(f"materials[0].extensions.{DISPLACEMENT}", "missing or bad image, normalImage or scale") \
            from None
