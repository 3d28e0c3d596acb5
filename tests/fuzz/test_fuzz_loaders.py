"""Fuzzing the input loaders (issue 18): whatever the input, a loader succeeds or raises InputError.

Each loader starts from a small valid input written by the real writers (or in the documented layout) and
reads it back after hypothesis mutates it:

* JSON files (native ``cameras.json`` and ``lights.json``, NeRF ``transforms.json``, track files, scene files):
  structure-aware mutations at any node of the parsed document: replaced by another type, NaN, ±Infinity,
  a huge, negative or fractional number, a 400-digit integer, an empty or wrong-length list, or a 100 000-deep
  nested list; keys deleted or added; list items deleted, duplicated or wrapped in a list;
* text files (Middlebury ``_par.txt``, COLMAP ``cameras.txt`` / ``images.txt``, RTI ``.lp``, ASCII PLY): tokens
  replaced by ``nan``, ``inf``, ``1e999``, ``-1``, huge counts, non-ASCII digits and garbage; lines deleted,
  duplicated, swapped or blanked; bytes flipped;
* binary files (PNG images and masks, binary PLY): bytes flipped, set, inserted, deleted and truncated, and a
  PNG's header size rewritten (with a valid CRC, so it reaches the size checks: 0, 1, 50 000, 2³¹ - 1, …).

A successful read is also checked for what it promises (finite cameras, in-range faces). Cases per loader:
``STRATA_FUZZ_EXAMPLES`` (default 200; ``make fuzz`` runs 10 000). Derandomized: every run draws the same
cases; ``STRATA_FUZZ_SEED`` draws others.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import struct
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from PIL import Image

from strata.capture.capture import Capture, Light
from strata.capture.formats.colmap import read_colmap
from strata.capture.formats.middlebury import read_middlebury
from strata.capture.formats.native import read_native, write_native
from strata.capture.formats.nerf import read_nerf
from strata.capture.formats.rti import read_rti
from strata.capture.tracks import Tracks, read_tracks, write_tracks
from strata.core.camera import intrinsics, look_at
from strata.core.errors import InputError

EXAMPLES = int(os.environ.get("STRATA_FUZZ_EXAMPLES", "200"))
SEED = os.environ.get("STRATA_FUZZ_SEED")
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=SEED is None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
pytestmark = pytest.mark.fuzz


def fuzz(test: Callable) -> Callable:
    """The shared hypothesis settings (and ``STRATA_FUZZ_SEED``, when set) on a fuzz test."""
    test = FUZZ(test)
    return seed(int(SEED))(test) if SEED is not None else test


# ------------------------------------------------------------------------------------------ mutations

DEEP = "\x00deep\x00"  # stands for a 100 000-deep nested list in the JSON text
SPECIAL = [None, True, False, "", "1", "abc", "a.png", "../x.png", [], {}, [0], [1, 2], [[1, 2], [3]], {"a": 1},
           0, 1, -1, 2, 3, 4, 7, 0.5, -0.5, 1.5, 12.5, 1e-300, 1e-8, 1e6, 1e300, -1e300, 2**31, 2**63, 65536, 50000,
           10**400, math.nan, math.inf, -math.inf, DEEP]
JSON_OPS = ("replace", "replace", "replace", "delete", "duplicate", "add_key", "wrap", "negate")
json_mutations = st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(JSON_OPS), st.sampled_from(SPECIAL)),
                          min_size=1, max_size=3)


def _paths(node: object, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for key, value in node.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _paths(value, (*prefix, i))
    return out


def _at(doc: object, path: tuple) -> object:
    for key in path:
        doc = doc[key]
    return doc


def mutate_json(doc: object, mutations: list[tuple]) -> str:
    """``doc`` with each (node index, operation, value) applied, as JSON text (NaN and Infinity as Python
    writes them, DEEP as a 100 000-deep list)."""
    doc = copy.deepcopy(doc)
    for index, op, value in mutations:
        paths = _paths(doc)
        path = paths[index % len(paths)]
        node = _at(doc, path)
        parent = _at(doc, path[:-1]) if path else None
        if op == "replace":
            new = copy.deepcopy(value)
        elif op == "negate" and isinstance(node, int | float) and not isinstance(node, bool):
            new = -node
        elif op == "wrap":
            new = [node]
        elif op == "add_key" and isinstance(node, dict):
            node[f"extra{index % 7}"] = copy.deepcopy(value)
            continue
        elif op == "delete" and parent is not None:
            del parent[path[-1]]
            continue
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(path[-1], copy.deepcopy(node))
            continue
        else:
            continue
        if parent is None:
            doc = new
        else:
            parent[path[-1]] = new
    return json.dumps(doc).replace(json.dumps(DEEP), "[" * 100_000 + "]" * 100_000)


BYTE_OPS = ("flip", "flip", "set", "insert", "delete", "truncate")
byte_mutations = st.lists(st.tuples(st.sampled_from(BYTE_OPS), st.integers(0, 10**6), st.integers(0, 255)),
                          min_size=1, max_size=4)


def mutate_bytes(data: bytes, mutations: list[tuple]) -> bytes:
    data = bytearray(data)
    for op, pos, value in mutations:
        i = pos % (len(data) + 1)
        if op == "flip" and i < len(data):
            data[i] ^= 1 << (value % 8)
        elif op == "set" and i < len(data):
            data[i] = value
        elif op == "insert":
            data[i:i] = bytes([value]) * (1 + value % 4)
        elif op == "delete":
            del data[i:i + 1 + value % 8]
        elif op == "truncate":
            del data[i:]
    return bytes(data)


TOKENS = ["nan", "NaN", "inf", "-inf", "1e999", "-1e999", "-1", "0", "-0", "1", "2", "3", "4", "3.5", "1e308",
          "99999999999", "4294967296", "abc", "²", "١٢", "0x10", "1_0", "#", "PINHOLE", "OPENCV", "a.png", ""]
TEXT_OPS = ("token", "token", "token", "delete_line", "duplicate_line", "swap_lines", "blank_line", "bytes")
text_mutations = st.lists(st.tuples(st.sampled_from(TEXT_OPS), st.integers(0, 10**6), st.integers(0, 10**6),
                                    st.sampled_from(TOKENS)), min_size=1, max_size=3)


def mutate_text(text: str, mutations: list[tuple]) -> bytes:
    lines = text.split("\n")
    raw = None
    for op, a, b, token in mutations:
        i = a % len(lines)
        if op == "token":
            tokens = lines[i].split(" ")
            tokens[b % len(tokens)] = token
            lines[i] = " ".join(tokens)
        elif op == "delete_line" and len(lines) > 1:
            del lines[i]
        elif op == "duplicate_line":
            lines.insert(i, lines[i])
        elif op == "swap_lines":
            j = b % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "blank_line":
            lines[i] = ""
        elif op == "bytes":
            raw = mutate_bytes("\n".join(lines).encode(), [("flip", a, b % 256)])
    return raw if raw is not None else "\n".join(lines).encode()


PNG_SIZES = [0, 1, 2, 8, 9, 13, 255, 65535, 50000, 2**31 - 1, 2**32 - 1]
png_header = st.tuples(st.sampled_from(PNG_SIZES), st.sampled_from(PNG_SIZES))


def with_png_size(data: bytes, size: tuple[int, int] | None) -> bytes:
    """The PNG with its IHDR width and height replaced (and the chunk's CRC recomputed)."""
    if size is None or len(data) < 33:
        return data
    ihdr = struct.pack(">II", *size) + data[24:29]
    return data[:16] + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF) + data[33:]


def outcome(load: Callable[[], object]) -> object:
    """Run a loader: its result, or None after an InputError whose message is one line. Anything else fails."""
    try:
        return load()
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
        return None


# ------------------------------------------------------------------------------------------ the inputs

W, H = 13, 9


def _cameras(names: list[str]) -> list:
    return [look_at([3 * math.cos(a), 0.5, 3 * math.sin(a)], [0, 0, 0], [0, 1, 0], intrinsics(20, W, H), W, H, name)
            for a, name in zip((0.0, 1.0), names, strict=True)]


def _png(path: Path, pixels: np.ndarray) -> Path:
    Image.fromarray(pixels).save(path)
    return path


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, Path]:
    """One valid input per layout, written by the real writers where there are some."""
    root = tmp_path_factory.mktemp("fuzz_base")
    rng = np.random.default_rng(18)
    src = root / "src"
    src.mkdir()
    images = [_png(src / f"v{i}.png", rng.integers(0, 256, (H, W, 3), dtype=np.uint8)) for i in range(2)]
    masks = [np.zeros((H, W), bool) for _ in images]
    for m in masks:
        m[2:7, 3:10] = True
    capture = Capture(images, _cameras([p.name for p in images]), source="fuzz",
                      lights=[Light(p.name, np.array([0.0, 0.6, -0.8]), 1.0) for p in images])
    out = {"native": write_native(capture, root / "native", masks=masks)}

    mb = root / "middlebury"
    mb.mkdir()
    rows = []
    for p, cam in zip(images, capture.cameras, strict=True):
        shutil.copy(p, mb / p.name)
        rows.append(" ".join([p.name, *(repr(float(v)) for v in (*cam.K.ravel(), *cam.R.ravel(), *cam.t))]))
    (mb / "fz_par.txt").write_text(f"{len(rows)}\n" + "\n".join(rows) + "\n")
    out["middlebury"] = mb

    rti = root / "rti"
    rti.mkdir()
    for p in images:
        shutil.copy(p, rti / p.name)
    (rti / "dirs.lp").write_text(f"{len(images)}\n{images[0].name} 0.3368 0.9254 0.1736\n"
                                 f"{images[1].name} 0.9987 0 -0.05\n")  # the second just below the horizon
    out["rti"] = rti

    nerf = root / "nerf"
    (nerf / "images").mkdir(parents=True)
    frames = []
    for p, cam in zip(images, capture.cameras, strict=True):
        shutil.copy(p, nerf / "images" / p.name)
        A = cam.R.T @ np.diag([1.0, -1.0, -1.0])  # OpenCV camera-to-world → OpenGL's
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = A, cam.centre
        frames.append({"file_path": f"images/{p.stem}", "transform_matrix": M.tolist()})
    (nerf / "transforms.json").write_text(json.dumps({"camera_angle_x": 2 * math.atan(W / 40), "w": W, "h": H,
                                                      "frames": frames}))
    out["nerf"] = nerf

    colmap = root / "colmap"
    (colmap / "images").mkdir(parents=True)
    lines = []
    for k, (p, cam) in enumerate(zip(images, capture.cameras, strict=True), start=1):
        shutil.copy(p, colmap / "images" / p.name)
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(cam.R).as_quat()
        lines += [" ".join(map(str, [k, w, x, y, z, *cam.t, 1, p.name])), "1.0 2.0 -1 3.5 4.5 7"]
    (colmap / "cameras.txt").write_text(f"# Camera list\n1 PINHOLE {W} {H} 20 20 {W / 2} {H / 2}\n")
    (colmap / "images.txt").write_text("# Image list\n" + "\n".join(lines) + "\n")
    out["colmap"] = colmap

    from scipy.spatial.transform import Rotation

    X = rng.normal(size=(6, 3))
    R = Rotation.from_euler("xy", np.column_stack([np.linspace(0, 20, 5), np.linspace(0, 40, 5)]),
                            degrees=True).as_matrix()
    xy = np.einsum("fij,pj->fpi", R[:, :2], X) * 10 + 40
    x, y = xy[..., 0], xy[..., 1]
    x[1, 2] = y[1, 2] = np.nan
    out["tracks"] = write_tracks(root / "tracks.json", Tracks(x, y, 80, 80, tuple(f"f{i}.png" for i in range(5))))

    mesh = trimesh.creation.icosphere(0)
    mesh.visual = trimesh.visual.TextureVisuals(uv=rng.uniform(size=(len(mesh.vertices), 2)))
    mesh.export(root / "mesh.ply", encoding="ascii")
    out["ply_ascii"] = root / "mesh.ply"
    mesh.export(root / "mesh_binary.ply")
    out["ply_binary"] = root / "mesh_binary.ply"

    scene = root / "scene"
    scene.mkdir()
    shutil.copy(root / "mesh.ply", scene / "box.ply")
    _png(scene / "tex.png", rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
    (scene / "scene.json").write_text(json.dumps({
        "objects": [{"mesh": "box.ply", "translate": [0, 0, 0], "rotate": [0, 30, 0], "scale": 1.0,
                     "material": {"colour": [0.5, 0.5, 0.5], "texture": "tex.png", "ambient": 0.2, "diffuse": 0.8,
                                  "specular": 0.3, "shininess": 32}},
                    {"mesh": "box.ply", "transform": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2], [0, 0, 0, 1]]}],
        "lights": [{"direction": [0.3, 0.5, 0.8], "colour": [1, 1, 1]}],
        "ambient": [1, 1, 1], "background": [0, 0, 0], "up": [0, 1, 0]}))
    out["scene"] = scene / "scene.json"
    return out


def _copy(folder: Path) -> Path:
    dest = Path(tempfile.mkdtemp(prefix="strata_fuzz_")) / folder.name
    shutil.copytree(folder, dest)
    return dest


def _load_capture(read: Callable[[Path], Capture], folder: Path) -> Capture:
    """Read a capture and decode everything it holds; check what a read capture promises."""
    capture = read(folder)
    for i, cam in enumerate(capture.cameras):
        assert all(np.isfinite(a).all() for a in (cam.K, cam.R, cam.t)) and cam.width > 0 and cam.height > 0
        capture.image(i)
        if capture.masks is not None:
            capture.mask(i)
    for light in capture.lights or ():
        assert np.isfinite(light.direction).all() and light.intensity > 0
    return capture


def _run_in(folder: Path, relative: str, data: bytes, read: Callable[[Path], Capture]) -> None:
    work = _copy(folder)
    try:
        (work / relative).write_bytes(data)
        outcome(lambda: _load_capture(read, work))
    finally:
        shutil.rmtree(work.parent, ignore_errors=True)


# ------------------------------------------------------------------------------------------ the loaders


@pytest.mark.filterwarnings("ignore:.*at or below the horizon")
def test_the_base_inputs_load(base):
    for name, read in (("native", read_native), ("middlebury", read_middlebury), ("nerf", read_nerf),
                       ("colmap", read_colmap), ("rti", read_rti)):
        assert len(_load_capture(read, base[name])) == 2, name
    assert read_tracks(base["tracks"]).frames == 5
    for name in ("ply_ascii", "ply_binary"):
        assert len(_read_ply(base[name])[0].faces) == 20
    assert len(_load_scene(base["scene"]).objects) == 2


@pytest.mark.parametrize("name", ["cameras.json", "lights.json"])
@fuzz
@given(mutations=json_mutations)
def test_native_json(base, name, mutations):
    doc = json.loads((base["native"] / name).read_text())
    _run_in(base["native"], name, mutate_json(doc, mutations).encode(), read_native)


@pytest.mark.parametrize("name", ["images/v0.png", "masks/v1.png"])
@fuzz
@given(mutations=byte_mutations, size=st.none() | png_header)
def test_native_png(base, name, mutations, size):
    data = (base["native"] / name).read_bytes()
    _run_in(base["native"], name, with_png_size(mutate_bytes(data, mutations) if size is None else data, size),
            read_native)


@fuzz
@given(mutations=text_mutations)
def test_middlebury_par(base, mutations):
    _run_in(base["middlebury"], "fz_par.txt", mutate_text((base["middlebury"] / "fz_par.txt").read_text(), mutations),
            read_middlebury)


@pytest.mark.filterwarnings("ignore:.*at or below the horizon")
@fuzz
@given(mutations=text_mutations)
def test_rti_lp(base, mutations):
    _run_in(base["rti"], "dirs.lp", mutate_text((base["rti"] / "dirs.lp").read_text(), mutations), read_rti)


@fuzz
@given(mutations=json_mutations)
def test_nerf_transforms(base, mutations):
    doc = json.loads((base["nerf"] / "transforms.json").read_text())
    _run_in(base["nerf"], "transforms.json", mutate_json(doc, mutations).encode(), read_nerf)


@pytest.mark.parametrize("name", ["cameras.txt", "images.txt"])
@fuzz
@given(mutations=text_mutations)
def test_colmap_text(base, name, mutations):
    _run_in(base["colmap"], name, mutate_text((base["colmap"] / name).read_text(), mutations), read_colmap)


def _read_ply(path: Path):
    """Both mesh readers: the scene loader's (a mesh file as a scene) and ``strata displace``'s."""
    from strata.cli.displace import read_mesh
    from strata.exchange.scene_file import load_scene

    scene = load_scene(path)
    mesh = read_mesh(path, "HIGH")
    for m in (scene.objects[0].mesh, mesh):
        assert m.faces.min() >= 0 and m.faces.max() < len(m.positions) and np.isfinite(m.positions).all()
    return mesh, scene


def _in_temp_file(suffix: str, data: bytes, load: Callable[[Path], object]) -> None:
    with tempfile.TemporaryDirectory(prefix="strata_fuzz_") as tmp:
        path = Path(tmp) / f"input{suffix}"
        path.write_bytes(data)
        outcome(lambda: load(path))


@fuzz
@given(mutations=text_mutations)
def test_ply_ascii(base, mutations):
    _in_temp_file(".ply", mutate_text(base["ply_ascii"].read_text(), mutations), _read_ply)


@fuzz
@given(mutations=byte_mutations)
def test_ply_binary(base, mutations):
    _in_temp_file(".ply", mutate_bytes(base["ply_binary"].read_bytes(), mutations), _read_ply)


@fuzz
@given(mutations=json_mutations)
def test_track_file(base, mutations):
    def load(path: Path) -> None:
        tracks = read_tracks(path)
        assert tracks.x.shape == tracks.y.shape and not np.isinf(tracks.x).any()

    _in_temp_file(".json", mutate_json(json.loads(base["tracks"].read_text()), mutations).encode(), load)


def _load_scene(path: Path):
    from strata.exchange.scene_file import load_scene

    scene = load_scene(path)
    for obj in scene.objects:
        assert np.isfinite(obj.transform).all()
    return scene


@fuzz
@given(mutations=json_mutations)
def test_scene_file(base, mutations):
    folder = _copy(base["scene"].parent)
    try:
        path = folder / "scene.json"
        path.write_text(mutate_json(json.loads(path.read_text()), mutations))
        outcome(lambda: _load_scene(path))
    finally:
        shutil.rmtree(folder.parent, ignore_errors=True)
