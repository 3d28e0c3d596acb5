"""Strata models in Blender: ``strata blender addon`` writes the add-on, ``strata blender render`` draws through it.

Issue 16, docs/blender.md.

``addon`` writes the installable Blender add-on (Blender 4.2+: Edit → Preferences → Add-ons → Install from Disk),
which imports a Strata ``.glb`` with its dynamic texture as a shader node graph. ``render`` draws each camera of a
``cameras.json`` (as ``strata render --cameras`` takes it) headless through Blender with that add-on, EEVEE or
Cycles, into ``DIR/<file stem>.png``; ``--light x,y,z`` is the world direction toward the light for a relightable
model (default: as ``strata render``). Blender runs from a separate environment with PyPI's ``bpy``
(``make blender`` makes ``.venv-blender``; ``STRATA_BLENDER_PYTHON`` names another).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from tqdm import tqdm

from strata.apps.blender import DICING, ENGINES, blender_python, render, write_addon_zip
from strata.cli.outputs import FILE, FOLDER, Output, add_overwrite_option, plan
from strata.cli.render import parse_vector, read_cameras
from strata.core.errors import InputError
from strata.core.outputs import atomic_path
from strata.exchange.model_file import read_any_glb
from strata.exchange.scene_file import load_scene


def positive(text: str) -> int:
    if not text.isdecimal() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return int(text)


def pixels(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.05 <= value <= 64:  # below 0.05 px a small render already dices into millions of micropolygons
        raise argparse.ArgumentTypeError(f"expected a size in pixels in 0.05..64, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("blender", help="the Blender add-on, and renders through Blender",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    addon = actions.add_parser("addon", help="write the installable Blender add-on (.zip)")
    addon.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.zip", help="the add-on zip to write")
    add_overwrite_option(addon)
    addon.set_defaults(func=run_addon)
    draw = actions.add_parser("render", help="render a model's cameras headless through Blender")
    draw.add_argument("model", metavar="MODEL", type=Path,
                      help="a Strata .glb model: a dynamic texture, a displacement map or both")
    draw.add_argument("--cameras", type=Path, required=True, metavar="CAMERAS.json", help="native cameras.json")
    draw.add_argument("-o", "--output", type=Path, required=True, metavar="DIR",
                      help="new (or empty) folder for the pictures")
    add_overwrite_option(draw)
    draw.add_argument("--light", type=parse_vector, metavar="x,y,z",
                      help="world direction toward the light (relightable models; default as strata render)")
    draw.add_argument("--engine", choices=ENGINES, default="eevee", help="Blender's renderer (default eevee)")
    draw.add_argument("--samples", type=positive, default=1,
                      help="samples per pixel (default 1: one sample at each pixel centre, as strata render; more "
                           "antialias with Blender's 1.5-pixel filter)")
    draw.add_argument("--dicing-rate", type=pixels, default=DICING, metavar="PX",
                      help=f"displaced models: Cycles' micropolygon size in pixels (default {DICING:g}; EEVEE "
                           "subdivides uniformly instead)")
    draw.set_defaults(func=run_render)


def run_addon(args: argparse.Namespace) -> int:
    plan(args, [Output(args.output, FILE)])
    if args.output.suffix.lower() != ".zip":
        raise InputError(args.output, "-o", "expected a .zip file name (Blender installs add-ons from zips)")
    with atomic_path(args.output) as tmp:
        write_addon_zip(tmp)
    print(f"wrote the Blender add-on -> {args.output} (Blender 4.2+: Preferences → Add-ons → Install from Disk)")
    return 0


def check_model(path: Path) -> None:
    """Refuse what the add-on cannot draw, before Blender starts: not a file, not a Strata .glb (a model with a
    dynamic texture, a displacement map, or both)."""
    if not path.is_file():
        raise InputError(path, "file", "not found")
    if path.suffix.lower() != ".glb":
        raise InputError(path, "file", "expected a Strata .glb model")
    read_any_glb(path)  # validated: any bad field is one InputError line


def run_render(args: argparse.Namespace) -> int:
    plan(args, [Output(args.output, FOLDER)], [args.model, args.cameras])
    check_model(args.model)
    cameras = read_cameras(args.cameras)
    for camera in cameras:
        if camera.K[0, 1] != 0:
            warnings.warn(f"{args.cameras}: {camera.name}: K[0][1] (skew {camera.K[0, 1]:g}) has no Blender "
                          "equivalent and is left out", stacklevel=1)
    blender_python()  # before anything is written: says to run `make blender` when missing
    light = load_scene(args.model, args.light).lights[0].direction  # strata render's default light
    with atomic_path(args.output) as tmp:
        tmp.mkdir()
        with tqdm(total=len(cameras), desc=f"rendering (blender {args.engine})", unit="view", disable=None) as bar:
            render(args.model, [c.to_dict() for c in cameras], light, args.engine, args.samples, tmp,
                   lambda name: bar.update(), args.dicing_rate)
    print(f"rendered {len(cameras)} view{'s' if len(cameras) != 1 else ''} of {args.model} with blender "
          f"{args.engine} -> {args.output}")
    return 0
