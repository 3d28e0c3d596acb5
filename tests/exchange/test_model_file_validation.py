"""The model-file readers refuse damaged files with one InputError line naming the field (issue 18)."""

from __future__ import annotations

import ast
import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from fixtures.lit_captures import relief_capture

from strata.core.colour import srgb_to_linear
from strata.core.errors import InputError
from strata.core.mesh import quad
from strata.eval.relight import to_surface_frame
from strata.exchange.gltf_container import MAX_PIXELS
from strata.exchange.model_file import (
    DISPLACEMENT,
    EXTENSION,
    read_displaced_glb,
    read_model_glb,
    write_displaced_glb,
    write_model_glb,
)
from strata.model.displacement_bake import DisplacementMap
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relightable import fit_relightable

DT = f"materials[0].extensions.{EXTENSION}"
DISP = f"materials[0].extensions.{DISPLACEMENT}"


@pytest.fixture(scope="module")
def originals(tmp_path_factory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("valid")
    photos, lights = relief_capture(count=8, size=8)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    model = fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(3, 1, 1)), 4).stored()
    v, u = np.mgrid[0:8, 0:8] / 7.0
    height = (0.2 * np.exp(-((u - 0.4) ** 2 + (v - 0.5) ** 2) / 0.05)).astype(np.float32)
    normals = np.dstack([np.zeros((8, 8, 2)), np.ones((8, 8, 1))]).astype(np.float32)
    dmap = DisplacementMap(quad(2.0, 1.5), height, normals, np.float32([[0, 0.2], [0, 0.2]]), 0.9)
    return {"model": write_model_glb(folder / "m.glb", model).read_bytes(),
            "displaced": write_displaced_glb(folder / "d.glb", dmap).read_bytes()}


def split(data: bytes) -> tuple[dict, bytearray]:
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n]), bytearray(data[28 + n:])


def pack(doc: dict, blob: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    return (struct.pack("<III", 0x46546C67, 2, 28 + len(text) + len(blob)) + struct.pack("<II", len(text), 0x4E4F534A)
            + text + struct.pack("<II", len(blob), 0x004E4942) + bytes(blob))


def view_of(doc: dict, blob: bytearray, index: int) -> tuple[int, int]:
    v = doc["bufferViews"][index]
    return v["byteOffset"], v["byteOffset"] + v["byteLength"]


def refused(path: Path, read) -> InputError:
    with pytest.raises(InputError) as info:
        read(path)
    assert "\n" not in str(info.value)
    return info.value


def ext(doc: dict, name: str = EXTENSION) -> dict:
    return doc["materials"][0]["extensions"][name]


def json_case(edit):
    def apply(doc, blob):
        edit(doc)
    return apply


def lut_nan(doc, blob):
    start, _ = view_of(doc, blob, ext(doc)["lut"]["bufferView"])
    blob[start:start + 2] = np.array([np.nan], "<f2").tobytes()


def position_nan(doc, blob):
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    start, _ = view_of(doc, blob, acc["bufferView"])
    blob[start:start + 4] = np.array([np.nan], "<f4").tobytes()


def index_beyond(doc, blob):
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
    start, _ = view_of(doc, blob, acc["bufferView"])
    blob[start:start + 2] = np.array([4], "<u2").tobytes()


def truncated_image(doc, blob):
    doc["bufferViews"][doc["images"][1]["bufferView"]]["byteLength"] //= 2


def huge_image(doc, blob):
    start, _ = view_of(doc, blob, doc["images"][1]["bufferView"])
    struct.pack_into(">II", blob, start + 16, 2**16, 2**16)
    struct.pack_into(">I", blob, start + 29, zlib.crc32(blob[start + 12:start + 29]))


def wrong_image_size(doc, blob):
    ext(doc)["channels"][1]["images"] = ext(doc)["channels"][0]["images"][:1]  # Y's 8×8 image where U's 4×4 goes


def mesh_case(edit):
    def apply(doc, blob):
        edit(doc["meshes"][0]["primitives"][0])
    return apply


MODEL_CASES = {  # name: (edit of (doc, blob), field the error names, words in the message)
    "view is a list": (json_case(lambda d: d["bufferViews"].__setitem__(7, [])), "bufferViews[7]",
                       "expected an object"),
    "negative count": (json_case(lambda d: d["accessors"][0].__setitem__("count", -1)), "accessors[0].count", "-1"),
    "count too large": (json_case(lambda d: d["accessors"][0].__setitem__("count", 5)), "accessors[0].count", "bytes"),
    "count a string": (json_case(lambda d: d["accessors"][0].__setitem__("count", "4")), "accessors[0].count",
                       "got '4'"),
    "factor 0": (json_case(lambda d: ext(d)["channels"][1].__setitem__("factor", 0)), f"{DT}.channels[1].factor", "0"),
    "factor true": (json_case(lambda d: ext(d)["channels"][1].__setitem__("factor", True)), f"{DT}.channels[1].factor",
                    "true"),
    "factor 2.0": (json_case(lambda d: ext(d)["channels"][1].__setitem__("factor", 2.0)), f"{DT}.channels[1].factor",
                   "integer"),
    "lut resolution 999": (json_case(lambda d: ext(d)["lut"].__setitem__("resolution", 999)), f"{DT}.lut", "999×999"),
    "lut domain": (json_case(lambda d: ext(d)["lut"].__setitem__("domain", "cube")), f"{DT}.lut.domain", "cube"),
    "lut components": (json_case(lambda d: ext(d)["lut"].__setitem__("components", 4)), f"{DT}.lut.components", "5"),
    "no lut": (json_case(lambda d: ext(d).pop("lut")), f"{DT}.lut", "missing"),
    "lut NaN": (lut_nan, f"{DT}.lut", "non-finite"),
    "NaN scale": (json_case(lambda d: ext(d)["channels"][0]["scale"].__setitem__(0, math.nan)),
                  f"{DT}.channels[0].scale[0]", "finite"),
    "huge bias": (json_case(lambda d: ext(d)["channels"][2]["bias"].__setitem__(0, 1e300)),
                  f"{DT}.channels[2].bias[0]", "1e+300"),
    "no channels": (json_case(lambda d: ext(d).__setitem__("channels", [])), f"{DT}.channels", "3"),
    "channel renamed": (json_case(lambda d: ext(d)["channels"][0].__setitem__("name", "R")), f"{DT}.channels[0].name",
                        "'Y'"),
    "planes 0": (json_case(lambda d: ext(d)["channels"][0].__setitem__("planes", 0)), f"{DT}.channels[0].planes", "0"),
    "too many planes": (json_case(lambda d: ext(d)["channels"][0].__setitem__("planes", 2**24)),
                        f"{DT}.channels[0].planes", "values"),
    "width": (json_case(lambda d: ext(d).__setitem__("width", 9)), f"{DT}.channels[0].width", "9"),
    "huge texture": (json_case(lambda d: ext(d).update(width=2**20, height=2**20)), f"{DT}.width",
                     str(MAX_PIXELS)),
    "parameter": (json_case(lambda d: ext(d).__setitem__("parameter", "time")), f"{DT}.parameter", "time"),
    "image index": (json_case(lambda d: ext(d)["channels"][0]["images"].__setitem__(0, 99)),
                    f"{DT}.channels[0].images[0]", "images"),
    "truncated image": (truncated_image, "images[1]", "unreadable PNG"),
    "huge image": (huge_image, "images[1]", str(MAX_PIXELS)),
    "image of another size": (wrong_image_size, "images[1]", "needs 4×4"),
    "view past the buffer": (json_case(lambda d: d["bufferViews"][0].__setitem__("byteOffset", 10**6)),
                             "bufferViews[0].byteOffset", "holds"),
    "buffer longer than the chunk": (json_case(lambda d: d["buffers"][0].__setitem__("byteLength", 10**6)),
                                     "buffers[0].byteLength", "BIN chunk"),
    "external buffer": (json_case(lambda d: d["buffers"][0].__setitem__("uri", "x.bin")), "buffers[0]", "external"),
    "NaN position": (position_nan, "accessors[0]", "non-finite"),
    "index beyond the vertices": (index_beyond, "accessors[3]", "vertex index 4"),
    "no texture coordinates": (mesh_case(lambda p: p["attributes"].pop("TEXCOORD_0")),
                               "meshes[0].primitives[0].attributes.TEXCOORD_0", "texture coordinates"),
    "positions as VEC2": (json_case(lambda d: d["accessors"][0].__setitem__("type", "VEC2")), "accessors[0].type",
                          "VEC3"),
    "indices as floats": (json_case(lambda d: d["accessors"][3].__setitem__("componentType", 5126)),
                          "accessors[3].componentType", "5126"),
    "lines": (mesh_case(lambda p: p.__setitem__("mode", 1)), "meshes[0].primitives[0].mode", "triangles"),
    "no meshes": (json_case(lambda d: d.__setitem__("meshes", [])), "meshes", "at least 1"),
}


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_a_damaged_model_field_is_named(tmp_path, originals, case):
    edit, field, words = MODEL_CASES[case]
    doc, blob = split(originals["model"])
    edit(doc, blob)
    path = tmp_path / "bad.glb"
    path.write_bytes(pack(doc, blob))
    error = refused(path, read_model_glb)
    assert error.field == field and words in error.message, str(error)


DISPLACED_CASES = {
    "infinite scale": (lambda d: ext(d, DISPLACEMENT).__setitem__("scale", math.inf), f"{DISP}.scale", "Infinity"),
    "negative scale": (lambda d: ext(d, DISPLACEMENT).__setitem__("scale", -0.1), f"{DISP}.scale", "-0.1"),
    "scale a string": (lambda d: ext(d, DISPLACEMENT).__setitem__("scale", "0.2"), f"{DISP}.scale", "got '0.2'"),
    "face count": (lambda d: ext(d, DISPLACEMENT)["faceRange"].__setitem__("count", 3), f"{DISP}.faceRange.count", "3"),
    "face range view": (lambda d: ext(d, DISPLACEMENT)["faceRange"].__setitem__("bufferView", 0), f"{DISP}.faceRange",
                        "bytes"),
    "height image is the normal map": (lambda d: ext(d, DISPLACEMENT).__setitem__("image", ext(d, DISPLACEMENT)[
        "normalImage"]), "images[1]", "needs 16-bit grey"),
    "hit fraction": (lambda d: ext(d, DISPLACEMENT).__setitem__("hitFraction", 2), f"{DISP}.hitFraction", "2"),
    "no normals": (lambda d: d["meshes"][0]["primitives"][0]["attributes"].pop("NORMAL"),
                   "meshes[0].primitives[0].attributes.NORMAL", "normals"),
}


@pytest.mark.parametrize("case", sorted(DISPLACED_CASES))
def test_a_damaged_displacement_field_is_named(tmp_path, originals, case):
    edit, field, words = DISPLACED_CASES[case]
    doc, blob = split(originals["displaced"])
    edit(doc)
    path = tmp_path / "bad.glb"
    path.write_bytes(pack(doc, blob))
    error = refused(path, read_displaced_glb)
    assert error.field == field and words in error.message, str(error)


def test_a_damaged_container_is_named(tmp_path, originals):
    data = originals["model"]
    path = tmp_path / "bad.glb"
    n = struct.unpack_from("<I", data, 12)[0]
    cases = [
        (data[:struct.unpack_from("<I", data, 8)[0] - 5], "header.length", "says"),
        (data[:8] + struct.pack("<I", 0xFFFFFFF0) + data[12:], "header.length", str(0xFFFFFFF0)),
        (data[:4] + struct.pack("<I", 1) + data[8:], "header.version", "1"),
        (data[:12] + struct.pack("<I", 0xFFFFFFF0) + data[16:], "JSON chunk.length", str(0xFFFFFFF0)),
        (data[:20 + n] + struct.pack("<I", 0xFFFFFFF0) + data[24 + n:], "BIN chunk.length", str(0xFFFFFFF0)),
        (data[:20 + n + 4] + b"XXXX" + data[28 + n:], "BIN chunk", "type"),
        (data[:20] + b"[" * 20_000 + b"]" * 20_000, "header.length", "says"),
    ]
    deep = b"[" * 100_000 + b"]" * 100_000
    cases.append((struct.pack("<III", 0x46546C67, 2, 20 + len(deep)) + struct.pack("<II", len(deep), 0x4E4F534A) + deep,
                   "JSON chunk", "not valid JSON"))
    text = b'{"a": 1e999999, "materials": NaN}'
    cases.append((struct.pack("<III", 0x46546C67, 2, 20 + len(text)) + struct.pack("<II", len(text), 0x4E4F534A) + text,
                  f"materials[0].extensions.{EXTENSION}", "no Strata dynamic texture"))
    for bad, field, words in cases:
        path.write_bytes(bad)
        error = refused(path, read_model_glb)
        assert error.field == field and words in error.message, str(error)


def test_the_readers_import_no_private_names():
    folder = Path(__file__).resolve().parents[2] / "strata"
    for name in ("exchange/gltf_container", "exchange/dynamic_texture_ext", "exchange/displacement_ext",
                 "exchange/model_file", "core/json_node"):
        tree = ast.parse((folder / f"{name}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert not any(a.name.startswith("_") for a in node.names), f"{name} imports {node.names}"
