"""Fuzzing the model-file readers (issue 18): whatever the bytes, a reader gives a valid model or InputError.

Two small real Strata files (a relightable dynamic texture; a displacement map over a quad) are mutated by
hypothesis: bytes flipped anywhere or in the BIN chunk, floats planted in the BIN chunk, truncation (with and
without a header that agrees), chunk lengths and types replaced, characters of the JSON text replaced, PNG
headers rewritten, and JSON fields replaced by another type, NaN, ±Infinity, huge, negative or deeply nested
values, or deleted (the container's lengths then rebuilt, so the change reaches the deepest checks). The read
runs with warnings as errors and numpy's floating-point errors raised. A file that reads must also render: a
tiny software frame of it is finite everywhere.

Cases per loader: ``STRATA_FUZZ_EXAMPLES`` (default 200; ``make fuzz`` sets 10000). Derandomized, so every
run draws the same cases; set ``STRATA_FUZZ_SEED`` to draw others.
"""

from __future__ import annotations

import copy
import json
import math
import os
import struct
import warnings
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera
from strata.core.errors import InputError

EXAMPLES = int(os.environ.get("STRATA_FUZZ_EXAMPLES", "200"))
SEED = os.environ.get("STRATA_FUZZ_SEED")
settings.register_profile("strata-fuzz", max_examples=EXAMPLES, deadline=None, database=None,
                          derandomize=SEED is None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                 HealthCheck.filter_too_much])
FUZZ = settings.get_profile("strata-fuzz")
pytestmark = pytest.mark.fuzz

GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
DEEP = "\x00deep\x00"  # stands for a 100 000-deep nested list in the JSON text
SPECIAL = [None, True, False, "", "7", "abc", [], {}, [0], [[]], {"a": 1}, 0, 1, -1, 2, 3, 4, 5, 7, 8, 16, 255, 256,
           999, 4096, 65535, 65536, 2**24, 2**31 - 1, 2**31, -2**31, 2**32 - 1, 2**32, 0xFFFFFFF0, 2**53 + 1, 2**63,
           2**64, 10**400, 0.0, -0.0, 0.5, -0.5, 1.5, 1e-300, 1e-45, 1e-8, 1e6, 1e15, 1e38, 3.5e38, 1e300, -1e300,
           math.nan, math.inf, -math.inf, DEEP]


# -------------------------------------------------------------------------------------------- the files


def small_files(folder: Path) -> dict[str, Path]:
    """A relightable dynamic-texture model (8×8 texels, basis 3/1/1, a 4×4 LUT), the same model placed in a
    capture's world by a turned camera (with the +Y-up root), and a displacement map over a quad (8×8), written
    by the real writers."""
    from fixtures.lit_captures import relief_capture

    from strata.core.colour import srgb_to_linear
    from strata.core.mesh import quad
    from strata.eval.relight import to_surface_frame
    from strata.exchange.model_file import write_displaced_glb, write_model_glb
    from strata.model.displacement_bake import DisplacementMap
    from strata.model.dynamic_texture import DynamicTextureConfig
    from strata.model.image_plane import image_plane
    from strata.model.orientation import capture_orientation
    from strata.model.relightable import fit_relightable

    photos, lights = relief_capture(count=8, size=8)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    model = fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(3, 1, 1)), 4).stored()
    v, u = np.mgrid[0:8, 0:8] / 7.0
    height = (0.2 * np.exp(-((u - 0.4) ** 2 + (v - 0.5) ** 2) / 0.05)).astype(np.float32)
    normals = np.zeros((8, 8, 3), np.float32)
    normals[..., 2] = 1
    dmap = DisplacementMap(quad(2.0, 1.5), height, normals, np.float32([[0, 0.2], [0, 0.2]]), 0.9)
    camera = Camera(np.array([[9.0, 0.2, 3.4], [0.0, 8.0, 3.6], [0.0, 0.0, 1.0]]),
                    Rotation.from_euler("xyz", [20, -30, 10], degrees=True).as_matrix(), np.array([0.1, 0.2, 2.5]),
                    8, 8)
    plane = image_plane(camera)
    placed = write_model_glb(folder / "placed.glb", replace(model, mesh=plane.quad()),
                             capture_orientation([camera], plane.translation), plane)
    return {"model": write_model_glb(folder / "model.glb", model), "placed": placed,
            "displaced": write_displaced_glb(folder / "displaced.glb", dmap)}


def split(data: bytes) -> tuple[dict, bytes]:
    """The JSON document and BIN chunk of a well-formed .glb."""
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n]), data[28 + n:]


def pack(text: bytes, blob: bytes) -> bytes:
    """A .glb with consistent lengths around ``text`` (JSON) and ``blob`` (BIN)."""
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    total = 28 + len(text) + len(blob)
    return (struct.pack("<III", GLB_MAGIC, 2, total) + struct.pack("<II", len(text), JSON_CHUNK) + text
            + struct.pack("<II", len(blob), BIN_CHUNK) + blob)


def dumps(doc: object) -> bytes:
    text = json.dumps(doc, allow_nan=True)
    if DEEP in text:
        text = text.replace(json.dumps(DEEP), "[" * 100_000 + "]" * 100_000)
    return text.encode()


# -------------------------------------------------------------------------------------------- mutations


def paths_of(doc: object, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) to a value in ``doc``, containers included (not the root)."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        out.append((*prefix, key))
        out.extend(paths_of(value, (*prefix, key)))
    return out


def derived(value: object) -> list[object]:
    """Near misses of ``value``: off by one, negated, scaled, of another type."""
    if isinstance(value, bool):
        return [not value, int(value), str(value).lower()]
    if isinstance(value, int | float):
        return [value + 1, value - 1, -value, value * 2, value * 1000, float(value), str(value), [value],
                value + 0.5, value // 2 if isinstance(value, int) else value / 2]
    if isinstance(value, str):
        return [value + "x", value.upper(), value[:-1], 1, [value]]
    if isinstance(value, list):
        return [value[:-1], value + value[-1:], value[::-1], value * 2, [], [value], {"0": value}]
    if isinstance(value, dict):
        return [{}, [value], list(value.values()), {k: None for k in value}]
    return []


VALUES = st.one_of(st.sampled_from(SPECIAL), st.integers(), st.floats(), st.text(max_size=4),
                   st.lists(st.integers(-3, 300), max_size=4))


@st.composite
def json_mutation(draw, doc: dict) -> dict:
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = paths_of(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        op = draw(st.sampled_from(["replace", "replace", "replace", "derive", "derive", "delete", "duplicate"]))
        if op == "delete":
            del parent[key]
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(parent[key]))
        elif op == "derive" and derived(parent[key]):
            parent[key] = copy.deepcopy(draw(st.sampled_from(derived(parent[key]))))
        else:  # a copy: later mutations must not change SPECIAL's lists and objects
            parent[key] = copy.deepcopy(draw(VALUES))
    return doc


def flipped(data: bytes, positions: list[int], masks: list[int], start: int = 0) -> bytes:
    out = bytearray(data)
    for p, m in zip(positions, masks, strict=False):
        out[start + p % (len(data) - start)] ^= m
    return bytes(out)


@st.composite
def mutated(draw, original: bytes) -> bytes:
    """One mutation of a well-formed .glb's bytes."""
    doc, blob = split(original)
    json_end = 20 + struct.unpack_from("<I", original, 12)[0]
    kind = draw(st.sampled_from(["json", "json", "json", "json", "flip", "flip-bin", "plant", "truncate",
                                 "truncate-fixed", "chunk", "text", "png", "append"]))
    masks = st.lists(st.sampled_from([1, 2, 4, 8, 16, 32, 64, 128, 255, 0x7F, 0x80]), min_size=1, max_size=8)
    positions = st.lists(st.integers(0, len(original)), min_size=1, max_size=8)
    if kind == "json":
        return pack(dumps(draw(json_mutation(doc))), blob)
    if kind == "flip":
        return flipped(original, draw(positions), draw(masks))
    if kind == "flip-bin":
        return flipped(original, draw(positions), draw(masks), start=json_end + 8)
    if kind == "plant":  # a float32 or float16 bit pattern at an aligned spot of the BIN chunk
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf, 1e38, -3e38, 65504.0, 1e-40, 0.0, 2.0**64]))
        with np.errstate(over="ignore"):
            raw = np.array([value], "<f2" if draw(st.booleans()) else "<f4").tobytes()
        at = json_end + 8 + draw(st.integers(0, max(0, len(blob) // len(raw) - 1))) * len(raw)
        return original[:at] + raw + original[at + len(raw):]
    if kind == "truncate":
        return original[:draw(st.integers(0, len(original) - 1))]
    if kind == "truncate-fixed":  # the header's length agrees, the chunks do not
        cut = bytearray(original[:draw(st.integers(12, len(original) - 1))])
        struct.pack_into("<I", cut, 8, len(cut))
        return bytes(cut)
    if kind == "chunk":  # a length or type field of the header or a chunk header
        at = draw(st.sampled_from([4, 8, 12, 16, json_end, json_end + 4]))
        value = draw(st.one_of(st.sampled_from([0, 1, 3, 4, len(original), len(original) + 4, 0xFFFFFFF0,
                                                0xFFFFFFFF, json_end, len(blob) - 4, JSON_CHUNK, BIN_CHUNK]),
                               st.integers(0, 2**32 - 1)))
        out = bytearray(original)
        struct.pack_into("<I", out, at, value)
        return bytes(out)
    if kind == "text":  # characters of the JSON text replaced: digits change, syntax breaks
        out = bytearray(original)
        for p in draw(st.lists(st.integers(20, json_end - 1), min_size=1, max_size=4)):
            out[p] = ord(draw(st.sampled_from('0123456789-+.eE,:[]{}" nN')))
        return bytes(out)
    if kind == "png":  # an image's IHDR size or format rewritten, with a CRC that agrees
        images = [im for im in doc.get("images", []) if isinstance(im, dict)]
        view = doc["bufferViews"][images[draw(st.integers(0, len(images) - 1))]["bufferView"]]
        at = json_end + 8 + view["byteOffset"] + 8  # the IHDR chunk: length, type, then its 13 bytes
        out = bytearray(original)
        field = draw(st.sampled_from([(8, ">I"), (12, ">I"), (16, ">B"), (17, ">B")]))
        top = 255 if field[1] == ">B" else 2**32 - 1
        value = draw(st.one_of(st.sampled_from([0, 1, 2, 3, 4, 6, 8, 16, 9, 2**16, 2**27 + 1, 2**31, top]),
                               st.integers(0, top)))
        struct.pack_into(field[1], out, at + field[0], min(value, top))
        struct.pack_into(">I", out, at + 21, zlib.crc32(out[at + 4:at + 21]))
        return bytes(out)
    return original + draw(st.binary(min_size=1, max_size=64))  # "append"


# -------------------------------------------------------------------------------------------- outcomes


def read_strictly(load, path: Path):
    """``load(path)`` with warnings as errors and numpy floating-point errors raised: the model, or None for an
    InputError (one line). Anything else propagates."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            try:
                return load(path)
            except InputError as e:
                assert "\n" not in str(e) and e.field, str(e)
                return None


def render_model(model) -> np.ndarray:
    """A 8×6 software frame of a dynamic-textured model, lit from a fixed direction."""
    from strata.render import software
    from strata.render.scene import framing_camera, single_model_scene

    scene = single_model_scene(model, np.array([0.3, 0.5, 0.81]))
    return software.render(scene, framing_camera(scene, 8, 6)).colour


def render_displaced(dmap) -> np.ndarray:
    """A 8×6 CPU ray-cast frame of a displacement map: its depth, texture coordinates and Lambert shading."""
    from strata.render.displacement_raycast import raycast_displaced
    from strata.render.displacement_volume import RaycastOptions, shade
    from strata.render.scene import Scene, SceneObject, framing_camera

    frame = raycast_displaced(dmap, framing_camera(Scene((SceneObject(dmap.base),)), 8, 6),
                              options=RaycastOptions(tight=True, variable=True))
    depth = np.where(np.isinf(frame.depth) & (frame.depth > 0), 0.0, frame.depth)  # +inf: nothing there
    return np.concatenate([depth.reshape(-1), frame.uv.reshape(-1), shade(frame, np.array([0.3, 0.5, 0.81]),
                                                                           0.8).reshape(-1)])


def render_placed(stored) -> np.ndarray:
    """A 8×8 software frame of a placed relightable model through its capture camera, lit from the front."""
    from strata.render import software
    from strata.render.scene import DirectionalLight, Scene, SceneObject

    scene = Scene((SceneObject.dynamic(stored.model, stored.plane.transform),),
                  (DirectionalLight(stored.plane.world_light(np.array([0.2, -0.3, -0.93]) / np.linalg.norm(
                      [0.2, -0.3, -0.93]))),))
    return software.render(scene, stored.plane.camera).colour


LOADERS = {"model": ("read_model_glb", render_model), "placed": ("read_any_glb", render_placed),
           "displaced": ("read_displaced_glb", render_displaced)}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    return folder, {name: path.read_bytes() for name, path in small_files(folder).items()}


def check(load, render, folder: Path, data: bytes) -> None:
    path = folder / "case.glb"
    path.write_bytes(data)
    model = read_strictly(load, path)
    if model is not None:
        image = render(model)
        assert np.isfinite(image).all(), "a model the reader accepted renders non-finite pixels"


def fuzz_test(name: str):
    from strata.exchange import model_file

    load, render = getattr(model_file, LOADERS[name][0]), LOADERS[name][1]

    @FUZZ
    @given(data=st.data())
    def test(files, data):
        folder, originals = files
        check(load, render, folder, data.draw(mutated(originals[name]), label="file"))

    return seed(int(SEED))(test) if SEED is not None else test


test_fuzz_read_model_glb = fuzz_test("model")
test_fuzz_read_placed_model_glb = fuzz_test("placed")
test_fuzz_read_displaced_glb = fuzz_test("displaced")


def test_the_unmutated_files_read_and_render(files):
    from strata.exchange import model_file

    folder, _ = files
    for name, (load, render) in LOADERS.items():
        path = folder / f"{name}.glb"
        model = read_strictly(getattr(model_file, load), path)
        assert model is not None and np.isfinite(render(model)).all()
