"""``strata render MODEL -o OUTDIR``: render a model or scene from cameras with any technique (thesis §4.4–4.6).

MODEL is a ``.glb`` model file or a ``.json`` scene (:mod:`strata.exchange.scene_file`). Cameras come from a
``cameras.json`` in the native layout (``--cameras``; ``--index I`` picks one), or one camera framing the
scene. One PNG per camera is written, named by the camera's ``file``; ``--aov depth,mask,normal`` adds
``NAME.depth.npy`` (camera z, float32, +inf where empty), ``NAME.mask.png`` and ``NAME.normal.npy`` (H×W×3
float32 unit normals in the camera's OpenCV axes, turned toward the camera, 0 where empty; every model kind).
``--technique`` is any technique of :mod:`strata.render.techniques`: the CPU reference (``software``), a GPU
dynamic-texture technique (``blend``, ``packed``, ``single``), or a displacement technique (``tetra``,
``planar``, ``pom``, ``bump``, ``software-tetra``); displaced and surface objects in one scene meet by depth.
``raster`` draws displaced models as their base meshes and mesh files as they are (the scan itself, for
comparison); ``--granularity`` where the dynamic textures' directions are taken (object, vertex, pixel).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.cli.outputs import FOLDER, Output, add_overwrite_option, plan
from strata.core.camera import Camera
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.jsonio import read_json
from strata.core.memory import check_fits
from strata.core.outputs import atomic_path
from strata.exchange.scene_file import load_scene, scene_files
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import GRANULARITIES, framing_camera
from strata.render.techniques import REGISTRY

AOVS = ("depth", "mask", "normal")
FRAME_BYTES_PER_PIXEL = 192  # peak memory of rendering a frame, per pixel (software, two meshes: about 160)


def parse_vector(text: str) -> np.ndarray:
    try:
        d = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z, got {text!r}") from None
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
        raise argparse.ArgumentTypeError(f"expected a finite non-zero x,y,z, got {text!r}")
    return d / np.linalg.norm(d)


def parse_size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    if not (w.isdecimal() and h.isdecimal()) or int(w) < 1 or int(h) < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 640x480, got {text!r}")
    return int(w), int(h)


def parse_aovs(text: str) -> tuple[str, ...]:
    names = tuple(n for n in text.split(",") if n)
    if not names or set(names) - set(AOVS):
        raise argparse.ArgumentTypeError(f"expected a comma list of {', '.join(AOVS)}, got {text!r}")
    return names


def add_technique_options(parser: argparse.ArgumentParser) -> None:
    """--technique (any registered one) and --granularity, with the registry's summaries as help."""
    parser.add_argument("--technique", choices=tuple(REGISTRY), default="single", metavar="T",
                        help="; ".join(f"{t.name}: {t.summary}" for t in REGISTRY.values()) + " (default single)")
    parser.add_argument("--granularity", choices=GRANULARITIES, default="pixel",
                        help="where dynamic textures look up their direction (default pixel; blend and packed "
                             "take object)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("render", help="render a model or scene from cameras (CPU or GPU)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("model", metavar="MODEL", type=Path, help="a .glb model or a .json scene")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR",
                        help="new (or empty) folder for the pictures")
    add_overwrite_option(parser)
    parser.add_argument("--cameras", type=Path, metavar="CAMERAS.json", help="native cameras.json (default: one "
                        "camera framing the scene)")
    parser.add_argument("--index", type=int, metavar="I", help="render only camera I of --cameras")
    add_technique_options(parser)
    parser.add_argument("--aov", type=parse_aovs, default=(), metavar="depth,mask,normal",
                        help="extra outputs per camera: camera z, the object mask, camera-frame normals")
    parser.add_argument("--light", type=parse_vector, metavar="x,y,z",
                        help="one light toward world direction x,y,z, replacing the scene's")
    parser.add_argument("--size", type=parse_size, metavar="WxH",
                        help="image size (cameras' intrinsics are scaled to it; default 640x480 without --cameras)")
    parser.set_defaults(func=run)


def check_frame_size(size: tuple[int, int], source: object) -> None:
    """Refuse a frame of ``size`` = (width, height) whose buffers memory cannot hold, before allocating any."""
    w, h = size
    check_fits(w * h * FRAME_BYTES_PER_PIXEL, source, "size",
               f"a {w}×{h} frame (about {FRAME_BYTES_PER_PIXEL} bytes a pixel)")


def read_cameras(path: Path) -> list[Camera]:
    entries = read_json(path)
    if not isinstance(entries, list) or not entries:
        raise InputError(path, "cameras", "expected a non-empty JSON list of camera objects")
    return [Camera.from_dict(e, str(path)) for e in entries]


def resized(camera: Camera, size: tuple[int, int]) -> Camera:
    """The camera with its image scaled to ``size`` (pixel centres stay on the same rays)."""
    sx, sy = size[0] / camera.width, size[1] / camera.height
    scale = np.diag([sx, sy, 1.0])
    K = scale @ camera.K
    K[0, 2], K[1, 2] = (camera.K[0, 2] + 0.5) * sx - 0.5, (camera.K[1, 2] + 0.5) * sy - 0.5
    return Camera(K, camera.R, camera.t, size[0], size[1], camera.name)


def run(args: argparse.Namespace) -> int:
    plan(args, [Output(args.output, FOLDER)], [*scene_files(args.model), args.cameras])
    cameras = None
    if args.cameras is not None:
        cameras = read_cameras(args.cameras)
        if args.index is not None:
            if not 0 <= args.index < len(cameras):
                raise InputError("--index", "index", f"expected 0..{len(cameras) - 1}, got {args.index}")
            cameras = [cameras[args.index]]
        if args.size is None:
            for camera in cameras:
                check_frame_size((camera.width, camera.height), args.cameras)
    if args.size is not None:
        check_frame_size(args.size, "--size")
        if cameras is not None:
            cameras = [resized(c, args.size) for c in cameras]
    scene = load_scene(args.model, args.light)
    renderer = FrameRenderer(args.technique, args.granularity)
    if cameras is None:
        cameras = [framing_camera(scene, *(args.size or (640, 480)))]
    try:
        renderer.check(scene, args.model)
        with atomic_path(args.output) as tmp:
            tmp.mkdir()
            for camera in tqdm(cameras, desc=f"rendering ({args.technique})", unit="view", disable=None):
                frame = renderer.render(scene, camera, normals="normal" in args.aov)
                stem = Path(camera.name or "view").stem
                write_png(tmp / f"{stem}.png", linear_to_srgb8(frame.colour))
                if "depth" in args.aov:
                    np.save(tmp / f"{stem}.depth.npy", frame.depth)
                if "normal" in args.aov:
                    np.save(tmp / f"{stem}.normal.npy", frame.normal)
                if "mask" in args.aov:
                    write_png(tmp / f"{stem}.mask.png", frame.mask.astype(np.uint8) * 255)
    finally:
        renderer.release()
    print(f"rendered {len(cameras)} view{'s' if len(cameras) != 1 else ''} of {args.model} with {args.technique}"
          f" ({args.granularity}) -> {args.output}")
    return 0
