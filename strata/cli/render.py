"""``strata render MODEL -o OUTDIR``: render a model or scene from cameras with any technique (thesis §4.4–4.6).

MODEL is a ``.glb`` model file or a ``.json`` scene (:mod:`strata.exchange.scene_file`). Cameras come from a
``cameras.json`` in the native layout (``--cameras``; ``--index I`` picks one), or one camera framing the
scene. One PNG per camera is written, named by the camera's ``file``; ``--aov depth,mask`` adds
``NAME.depth.npy`` (camera z, float32, +inf where empty) and ``NAME.mask.png``. ``--technique`` picks the CPU
reference (``software``) or a GPU technique (``blend``, ``packed``, ``single``); ``--granularity`` where the
dynamic textures' directions are taken (object, vertex, pixel). A displacement-mapped model (``strata
displace``) is drawn by ``tetra``, ``planar``, ``pom``, ``bump`` or ``software-tetra``
(:mod:`strata.render.displaced`); ``raster`` draws a mesh file (the scan itself, for comparison).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.core.camera import Camera
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError, atomic_path
from strata.core.images import write_png
from strata.core.jsonio import read_json
from strata.exchange.glb import read_displaced_glb
from strata.exchange.scene_file import DEFAULT_LIGHT, load_scene
from strata.render.displaced import DISPLACEMENT_TECHNIQUES, DisplacedRenderer
from strata.render.scene import GRANULARITIES, Scene, SceneObject, framing_camera
from strata.render.techniques import TECHNIQUES, FrameRenderer

AOVS = ("depth", "mask")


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
    if not (w.isdigit() and h.isdigit()) or int(w) < 1 or int(h) < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 640x480, got {text!r}")
    return int(w), int(h)


def parse_aovs(text: str) -> tuple[str, ...]:
    names = tuple(n for n in text.split(",") if n)
    if not names or set(names) - set(AOVS):
        raise argparse.ArgumentTypeError(f"expected a comma list of {', '.join(AOVS)}, got {text!r}")
    return names


def add_technique_options(parser: argparse.ArgumentParser, displacement: bool = False) -> None:
    choices = (*TECHNIQUES, *DISPLACEMENT_TECHNIQUES, "raster") if displacement else TECHNIQUES
    parser.add_argument("--technique", choices=choices, default="single",
                        help="software (CPU reference) or a GPU technique (default single)"
                             + ("; tetra, planar, pom, bump, software-tetra for displaced models; raster for a mesh"
                                if displacement else ""))
    parser.add_argument("--granularity", choices=GRANULARITIES, default="pixel",
                        help="where dynamic textures look up their direction (default pixel; blend and packed "
                             "take object)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("render", help="render a model or scene from cameras (CPU or GPU)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("model", metavar="MODEL", type=Path, help="a .glb model or a .json scene")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR")
    parser.add_argument("--cameras", type=Path, metavar="CAMERAS.json", help="native cameras.json (default: one "
                        "camera framing the scene)")
    parser.add_argument("--index", type=int, metavar="I", help="render only camera I of --cameras")
    add_technique_options(parser, displacement=True)
    parser.add_argument("--aov", type=parse_aovs, default=(), metavar="depth,mask", help="extra outputs per camera")
    parser.add_argument("--light", type=parse_vector, metavar="x,y,z",
                        help="one light toward world direction x,y,z, replacing the scene's")
    parser.add_argument("--size", type=parse_size, metavar="WxH",
                        help="image size (cameras' intrinsics are scaled to it; default 640x480 without --cameras)")
    parser.set_defaults(func=run)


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
    displaced = args.technique in DISPLACEMENT_TECHNIQUES
    if displaced:
        dmap = read_displaced_glb(args.model)
        scene = Scene((SceneObject(dmap.base),))
        light = DEFAULT_LIGHT if args.light is None else args.light
        renderer = DisplacedRenderer(args.technique)
    else:
        scene = load_scene(args.model, args.light)
        renderer = FrameRenderer("single" if args.technique == "raster" else args.technique, args.granularity)
    if args.cameras is not None:
        cameras = read_cameras(args.cameras)
        if args.index is not None:
            if not 0 <= args.index < len(cameras):
                raise InputError("--index", "index", f"expected 0..{len(cameras) - 1}, got {args.index}")
            cameras = [cameras[args.index]]
        if args.size is not None:
            cameras = [resized(c, args.size) for c in cameras]
    else:
        cameras = [framing_camera(scene, *(args.size or (640, 480)))]
    try:
        if not displaced:
            renderer.check(scene)
        with atomic_path(args.output) as tmp:
            tmp.mkdir()
            for camera in tqdm(cameras, desc=f"rendering ({args.technique})", unit="view", disable=None):
                frame = renderer.render(dmap, camera, light) if displaced else renderer.render(scene, camera)
                stem = Path(camera.name or "view").stem
                write_png(tmp / f"{stem}.png", linear_to_srgb8(frame.colour))
                if "depth" in args.aov:
                    np.save(tmp / f"{stem}.depth.npy", frame.depth)
                if "mask" in args.aov:
                    write_png(tmp / f"{stem}.mask.png", frame.mask.astype(np.uint8) * 255)
    finally:
        renderer.release()
    print(f"rendered {len(cameras)} view{'s' if len(cameras) != 1 else ''} of {args.model} with {args.technique}"
          f"{'' if displaced else f' ({args.granularity})'} -> {args.output}")
    return 0
