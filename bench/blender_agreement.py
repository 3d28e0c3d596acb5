"""Blender beside the CPU reference (issue 16): one captured model rendered through the add-on and through
``strata render --technique software`` from the same cameras, with PSNR over the model's pixels, and a picture.

    .venv/bin/strata demo -o /tmp/demo_out --overwrite        # makes captured.glb (view-dependent)
    .venv/bin/python bench/blender_agreement.py --model /tmp/demo_out/captured.glb \\
        [--light X,Y,Z] [--views 3] [--front X,Y,Z --spread DEG] [--size 160x120] [--picture FILE.png]
    .venv/bin/strata relight build ../shared/data/uw_cse455_psmImages/buddha -o /tmp/buddha.glb   # relightable
    .venv/bin/python bench/blender_agreement.py --model /tmp/buddha.glb --light 0.3,-0.3,-0.9 --front 0,0,-1 \
        --spread 40

The cameras circle the model's bounding box (``framing_camera`` from ``--views`` directions, a little above it).
Each is rendered by ``strata blender render`` with EEVEE and with Cycles (one sample per pixel) and by the
software renderer; PSNR is over the pixels either picture covers, as in ``tests/apps/test_blender.py``. A
relightable model takes ``--light`` (world direction), given to both renderers. The picture's rows are the
software render, EEVEE, Cycles, and ten times each engine's absolute difference from the software render.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from strata.eval.relight import psnr
from strata.exchange.scene_file import load_scene
from strata.render.preview import contact_sheet
from strata.render.scene import framing_camera

ENGINES = ("eevee", "cycles")


def cameras_around(model: Path, views: int, size: tuple[int, int], light: str | None, front: str | None,
                   spread: float) -> list:
    """``views`` cameras framing the model from directions ``spread`` degrees around ``front`` (about the scene's
    up; 360: all around), a little above it."""
    scene = load_scene(model, None if light is None else vector(light))
    up = np.asarray(scene.up, np.float64)
    if front is None:  # framing_camera's front
        ahead = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
    else:
        ahead = vector(front)
    ahead = ahead - (ahead @ up) * up
    ahead /= np.linalg.norm(ahead)
    side = np.cross(up, ahead)
    angles = np.radians(np.arange(views) * 360.0 / views if spread >= 360 else
                        np.linspace(-spread / 2, spread / 2, views))
    cameras = []
    for i, a in enumerate(angles):
        direction = np.cos(a) * ahead + np.sin(a) * side + 0.35 * up
        camera = framing_camera(scene, *size, tuple(direction / np.linalg.norm(direction)))
        cameras.append(replace(camera, name=f"view{i:02d}.png"))
    return cameras


def vector(text: str) -> np.ndarray:
    v = np.array([float(x) for x in text.split(",")])
    return v / np.linalg.norm(v)


def render(command: list[str], model: Path, cameras_json: Path, out: Path, light: str | None) -> dict:
    light_args = [] if light is None else [f"--light={light}"]
    subprocess.run([sys.executable, "-m", "strata", *command, str(model), "--cameras", str(cameras_json), "-o",
                    str(out), *light_args], check=True, capture_output=True, text=True)
    return {p.name: np.asarray(Image.open(p).convert("RGB")) for p in sorted(out.glob("*.png"))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="a Strata .glb (e.g. the demo's captured.glb)")
    parser.add_argument("--light", help="world light direction x,y,z for a relightable model")
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--front", help="world direction x,y,z the cameras look from (default: framing_camera's)")
    parser.add_argument("--spread", type=float, default=360.0, help="degrees the cameras spread around --front")
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--picture", type=Path, help="where to write the picture (PNG)")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cameras = cameras_around(args.model, args.views, size, args.light, args.front, args.spread)
        (tmp / "cameras.json").write_text(json.dumps([c.to_dict() for c in cameras]))
        reference = render(["render", "--technique", "software"], args.model, tmp / "cameras.json", tmp / "software",
                           args.light)
        ours = {e: render(["blender", "render", "--engine", e], args.model, tmp / "cameras.json", tmp / e, args.light)
                for e in ENGINES}
    print(f"{args.model}: PSNR against strata render --technique software over the model's pixels, {args.size}")
    print(f"{'camera':>12s} " + " ".join(f"{e:>8s}" for e in ENGINES))
    scores = {}
    for name, ref in reference.items():
        row = []
        for e in ENGINES:
            mask = (ref.max(axis=2) > 0) | (ours[e][name].max(axis=2) > 0)
            row.append(psnr(ours[e][name], ref, mask))
        scores[name] = row
        print(f"{name:>12s} " + " ".join(f"{v:8.2f}" for v in row))
    if args.picture is not None:
        rows = [("software", list(reference.values()))] + [(e, [ours[e][n] for n in reference]) for e in ENGINES]
        for e in ENGINES:
            rows.append((f"|{e} - software| x 10", [np.clip(10 * np.abs(ours[e][n].astype(int) - r), 0, 255)
                                                    .astype(np.uint8) for n, r in reference.items()]))
        w, h = size
        gap = 4
        sheet = Image.fromarray(contact_sheet([im for _, images in rows for im in images], len(reference), gap))
        draw = ImageDraw.Draw(sheet)
        for r, (label, _) in enumerate(rows):  # each tile's label at its top left
            for c, name in enumerate(reference):
                text = f"{label} {scores[name][r - 1]:.1f} dB" if 1 <= r <= len(ENGINES) else label
                draw.text((gap + c * (w + gap) + 2, gap + r * (h + gap) + 2), text, fill=(255, 255, 0))
        args.picture.parent.mkdir(parents=True, exist_ok=True)
        sheet.save(args.picture)
        print(f"picture: {args.picture}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
