"""Issue 20's check: a relightable model rendered through its capture's camera reproduces the held-out photo.

A light stage (:mod:`strata.synthetic.light_stage`, ``--size``, ``--train`` + ``--test`` lights) is written as a
native capture whose ``cameras.json`` describes a real camera: a ``--fov``° horizontal field of view, turned
by ``--turn`` (Euler xyz degrees) and with the world origin ``--distance`` in front (the photos are the same
whatever the camera; only the model's placement depends on it). ``strata relight build`` fits the training
photos only; for each held-out light l (camera frame, from ``lights.json``) it runs

    strata relight render MODEL --light=l -o A.png
    strata render MODEL --cameras CAPTURE/cameras.json --index I --light=w --technique software -o B/
    strata render MODEL --cameras CAPTURE/cameras.json --index I --light=w -o G/     (the default: GPU single)

with w = Rᵀ l (docs/conventions.md), and prints PSNR(A, B), PSNR(A, G) and A, B against the photo, over the
relief's mask and over the whole image (∞: identical images). These are the real commands, run in this
process through ``strata.cli.main``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from strata.cli import main
from strata.core.camera import Camera
from strata.core.images import read_image
from strata.eval.relight import psnr
from strata.synthetic.light_stage import write_light_stage_capture


def _vector(v: np.ndarray) -> str:
    return ",".join(f"{float(x):.17g}" for x in v)


def train_folder(capture: Path, dest: Path, keep: list[str]) -> Path:
    """A copy of ``capture`` holding only the photos named in ``keep``."""
    (dest / "images").mkdir(parents=True)
    (dest / "masks").mkdir()
    for name in keep:
        shutil.copy(capture / "images" / name, dest / "images" / name)
        shutil.copy(capture / "masks" / name, dest / "masks" / name)
    for file in ("cameras.json", "lights.json"):
        entries = json.loads((capture / file).read_text())
        (dest / file).write_text(json.dumps([e for e in entries if e["file"] in keep]))
    return dest


def main_(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x192", help="image size WxH (default 256x192)")
    parser.add_argument("--train", type=int, default=48, help="training lights (default 48)")
    parser.add_argument("--test", type=int, default=8, help="held-out lights (default 8)")
    parser.add_argument("--fov", type=float, default=6.5, help="horizontal field of view, degrees (default 6.5)")
    parser.add_argument("--turn", default="20,-35,60", help="camera rotation, Euler xyz degrees")
    parser.add_argument("--distance", type=float, default=5.0, help="depth of the world origin (default 5)")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        capture = write_light_stage_capture(root / "capture", args.train, args.test, (width, height))
        focal = width / 2 / np.tan(np.radians(args.fov) / 2)
        R = Rotation.from_euler("xyz", [float(v) for v in args.turn.split(",")], degrees=True).as_matrix()
        K = np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]])
        info = json.loads((capture / "light_stage.json").read_text())
        names = info["train"] + info["test"]
        (capture / "cameras.json").write_text(json.dumps(
            [Camera(K, R, [0.0, 0.0, args.distance], width, height, n).to_dict() for n in names]))
        train = train_folder(capture, root / "train", info["train"])
        model = root / "model.glb"
        assert main(["relight", "build", str(train), "-o", str(model)]) == 0
        lights = {e["file"]: np.array(e["direction"]) for e in json.loads((capture / "lights.json").read_text())}
        mask = read_image(capture / "masks" / info["test"][0]) > 0
        mask = mask if mask.ndim == 2 else mask[..., 0]
        whole = np.ones_like(mask)
        rows = []
        for name in info["test"]:
            index = names.index(name)
            a_path, b_dir = root / f"relit_{name}", root / f"render_{index}"
            assert main(["relight", "render", str(model), f"--light={_vector(lights[name])}", "-o", str(a_path)]) == 0
            world = ["render", str(model), "--cameras", str(capture / "cameras.json"), "--index", str(index),
                     f"--light={_vector(R.T @ lights[name])}"]
            assert main([*world, "--technique", "software", "-o", str(b_dir)]) == 0
            assert main([*world, "-o", str(root / f"gpu_{index}")]) == 0
            a, b = read_image(a_path)[..., :3], read_image(b_dir / name)[..., :3]
            g = read_image(root / f"gpu_{index}" / name)[..., :3]
            photo = read_image(capture / "images" / name)[..., :3]
            rows.append((name, psnr(a, b, whole), psnr(a, g, whole), psnr(a, photo, mask), psnr(b, photo, mask),
                         psnr(a, photo, whole), psnr(b, photo, whole)))
    print(f"\n{width}×{height}, {args.fov:g}° field of view, camera turned {args.turn}, origin {args.distance:g} "
          f"ahead; {args.train} training lights, {args.test} held out")
    widths = (8, 8, 11, 11, 10, 10)
    print(f"{'held-out photo':16s} {'A vs B':>8s} {'A vs G':>8s} {'A vs photo':>11s} {'B vs photo':>11s} "
          f"{'A (whole)':>10s} {'B (whole)':>10s}   (dB; A relight render, B render --cameras, G the same on the "
          "GPU; mask = relief)")
    for row in [*rows, ("mean", *np.mean([r[1:] for r in rows], axis=0))]:
        print(f"{row[0]:16s} " + " ".join(f"{v:>{w}.2f}" for v, w in zip(row[1:], widths, strict=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
