"""``strata planar make|build|eval``: view-dependent textures of a nearly planar object (thesis §4.7.2, Fig. 4.5).

``make DEST`` renders the synthetic planar-relief capture (:mod:`strata.synthetic.planar_relief`). ``build
CAPTURE -o MODEL.glb`` rectifies every photo through its four corner markers into an S×S texture and fits the
view-dependent dynamic texture on one quad (:mod:`strata.model.planar_texture`).

``eval CAPTURE``: held-out views, view-dependent dynamic texture against flat texture mapping. The training
photos (``split.json``'s ``train``, or all but the ``--holdout K`` views spread over the capture) are
rectified; the dynamic texture at each ``--basis`` and the flat texture (the mean rectified texture) are
fitted to them, stored as the model file stores them (8-bit planes, float16 LUT), and drawn on the quad
z = 0, [−1, 1]² by the CPU reference renderer from each held-out photo's camera. Scores: PSNR and SSIM of
the sRGB 8-bit images over the quad's pixels, and the model's bytes. Prints a table; with ``-o DIR`` writes
``planar_eval.json``, ``planar_eval.png`` (PSNR against bytes) and ``planar_views.png`` (photo | dynamic
texture | flat for a few held-out views).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from strata.capture.capture import Capture
from strata.capture.formats import load_capture
from strata.cli.outputs import FILE, FOLDER, Output, add_overwrite_option, capture_inputs, plan
from strata.cli.relight import parse_basis
from strata.core import fields
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.jsonio import read_json
from strata.core.outputs import atomic_path
from strata.eval.plots import plot_psnr_vs_size
from strata.eval.relight import masked_ssim, psnr
from strata.exchange.model_file import write_model_glb
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.planar_texture import DEFAULT_SIZE, fit_flat, fit_planar, rectify_capture
from strata.render.scene import GRANULARITIES, Scene, SceneObject
from strata.render.software import render
from strata.synthetic.planar_relief import SPLIT_FILE, write_planar_relief_capture

EVAL_BASES = ((2, 1, 1), (4, 2, 2), (8, 3, 3))
EXAMPLE_VIEWS = 3


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("planar", help="view-dependent texture of a nearly planar object",
                                   description="A view-dependent dynamic texture on one quad, from photos "
                                               "rectified through four corner markers.")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    make = actions.add_parser("make", help="render the synthetic planar-relief capture",
                              description="Render a relief plate with corner markers from many directions.")
    make.add_argument("dest", metavar="DEST", type=Path, help="new (or empty) capture folder to write")
    add_overwrite_option(make)
    make.add_argument("--train", type=int, default=60, help="training views (default 60)")
    make.add_argument("--test", type=int, default=12, help="held-out views (default 12)")
    make.add_argument("--image-size", type=parse_image_size, default=(320, 240), metavar="WxH",
                      help="image size (default 320x240)")
    make.add_argument("--relief", type=float, default=0.05, help="relief height, plate half-width 1 (default 0.05)")
    make.add_argument("--seed", type=int, default=0, help="seed of the view spiral's start (default 0)")
    make.set_defaults(func=run_make)
    build = actions.add_parser("build", help="fit the view-dependent texture and write MODEL.glb",
                               description="Rectify the photos and fit a dynamic texture over view directions.")
    build.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with cameras and corner markers")
    build.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    add_overwrite_option(build)
    build.add_argument("--basis", type=parse_basis, default=(8, 3, 3), metavar="Y,U,V",
                       help="basis images per channel (default 8,3,3)")
    build.add_argument("--size", type=int, default=DEFAULT_SIZE, metavar="S", help=f"texture size (default "
                       f"{DEFAULT_SIZE})")
    build.set_defaults(func=run_build)
    ev = actions.add_parser("eval", help="held-out-view PSNR/SSIM/bytes: dynamic texture against flat",
                            description=__doc__.split("\n\n")[2].replace("``", ""))
    ev.add_argument("capture", metavar="CAPTURE", type=Path, help="capture with cameras and corner markers")
    group = ev.add_mutually_exclusive_group()
    group.add_argument("--test", type=Path, metavar="split.json",
                       help="train/test split (default: CAPTURE/split.json)")
    group.add_argument("--holdout", type=int, metavar="K", help="hold out K views spread over the capture")
    ev.add_argument("--basis", type=parse_basis, action="append", metavar="Y,U,V",
                    help="a dynamic-texture basis to evaluate (repeatable; default 2,1,1 4,2,2 8,3,3)")
    ev.add_argument("--size", type=int, default=DEFAULT_SIZE, metavar="S", help=f"texture size (default "
                    f"{DEFAULT_SIZE})")
    ev.add_argument("--granularity", choices=GRANULARITIES, default="object",
                    help="where the view direction is taken when drawing (default object: the plate's centre, "
                         "as in fitting)")
    ev.add_argument("-o", "--output", type=Path, default=None, metavar="DIR",
                    help="folder for planar_eval.json, planar_eval.png and planar_views.png")
    add_overwrite_option(ev)
    ev.set_defaults(func=run_eval)


def parse_image_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, got {text!r}") from None
    return width, height


def run_make(args: argparse.Namespace) -> int:
    plan(args, [Output(args.dest, FOLDER, "DEST")])
    with tqdm(total=args.train + args.test, desc="rendering views", unit="view", leave=False, disable=None) as bar:
        write_planar_relief_capture(args.dest, args.train, args.test, args.image_size, args.seed, args.relief,
                                    progress=bar.update)
    print(f"planar relief capture {args.dest}: {args.train} training + {args.test} held-out views, "
          f"{args.image_size[0]}×{args.image_size[1]}")
    return 0


def run_build(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    plan(args, [Output(args.output, FILE)], capture_inputs(args.capture))
    capture = load_capture(args.capture)
    with tqdm(total=len(capture), desc="rectifying", unit="view", leave=False, disable=None) as bar:
        views = rectify_capture(capture, size=args.size, progress=bar.update)
    model = fit_planar(views, DynamicTextureConfig(basis=args.basis))
    write_model_glb(args.output, model.stored())
    print(f"planar model {args.output}: {len(views)} views, {args.size}×{args.size} texture, basis "
          f"{'/'.join(map(str, model.basis_counts))}, {args.output.stat().st_size} bytes")
    return 0


def split_indices(capture: Capture, path: Path | None, split_file: Path | None, holdout: int | None
                  ) -> tuple[list[int], list[int]]:
    """(train, test) image indices: from a split file (``test``, and ``train`` or else the rest) or K held out."""
    n = len(capture)
    if holdout is not None:
        if not 1 <= holdout < n - 1:
            raise InputError("--holdout", "holdout", f"must be between 1 and {n - 2} for {n} views")
        test = sorted(set(np.round(np.linspace(0, n - 1, holdout)).astype(int).tolist()))
        return [i for i in range(n) if i not in test], test
    split_file = split_file or path / SPLIT_FILE
    if not split_file.is_file():
        raise InputError(split_file, "file", "not found: give --test split.json or --holdout K")
    split = fields.json_object(read_json(split_file), split_file, "split")
    index = {p.name: i for i, p in enumerate(capture.images)}
    lists = {}
    for key in ("train", "test"):
        if key not in split and key == "train":
            continue
        names = [fields.string(name, split_file, f"{key}[{i}]")
                 for i, name in enumerate(fields.json_list(split.get(key, fields.MISSING), split_file, key))]
        if not names:
            raise InputError(split_file, key, "expected a non-empty list of image names")
        missing = [name for name in names if name not in index]
        if missing:
            raise InputError(split_file, key, f"{missing[0]} is not an image of the capture")
        lists[key] = [index[name] for name in names]
    test = lists["test"]
    train = lists.get("train", [i for i in range(n) if i not in test])
    both = sorted(set(train) & set(test))
    if both:
        raise InputError(split_file, "test", f"{capture.images[both[0]].name} is in both train and test")
    return train, test


def evaluate_planar(capture: Capture, train: list[int], test: list[int], bases: list[tuple[int, int, int]],
                    size: int = DEFAULT_SIZE, granularity: str = "object", progress=None
                    ) -> tuple[list[dict], dict[str, list[np.ndarray]]]:
    """Per method (DT per basis, then flat): mean held-out PSNR and SSIM, bytes, per-view PSNR; and the
    renders (sRGB 8-bit) of every held-out view per method."""
    views = rectify_capture(capture, train, size, progress)
    models: list[tuple[str, DynamicModel]] = [
        (f"DT {b[0]}/{b[1]}/{b[2]}", fit_planar(views, DynamicTextureConfig(basis=b)).stored()) for b in bases]
    models.append(("flat", fit_flat(views).stored()))
    photos = [capture.image(i)[..., :3] for i in test]
    rows, renders = [], {}
    for name, model in models:
        scene = Scene((SceneObject.dynamic(model),))
        scores, images = [], []
        for i, photo in zip(test, photos, strict=True):
            frame = render(scene, capture.cameras[i], granularity)
            image = linear_to_srgb8(frame.colour)
            scores.append((psnr(image, photo, frame.mask), masked_ssim(image, photo, frame.mask)))
            images.append(image)
        renders[name] = images
        rows.append({"method": name, "basis": list(model.basis_counts), "psnr": float(np.mean([s[0] for s in scores])),
                     "ssim": float(np.mean([s[1] for s in scores])), "bytes": model.nbytes(),
                     "psnr_per_view": [float(s[0]) for s in scores]})
        if progress is not None:
            progress()
    return rows, renders


def run_eval(args: argparse.Namespace) -> int:
    if args.output is not None:
        plan(args, [Output(args.output, FOLDER)], [*capture_inputs(args.capture), args.test])
    capture = load_capture(args.capture)
    train, test = split_indices(capture, args.capture, args.test, args.holdout)
    bases = args.basis or list(EVAL_BASES)
    with tqdm(total=len(train) + len(bases) + 1, desc="rectifying and fitting", leave=False, disable=None) as bar:
        rows, renders = evaluate_planar(capture, train, test, bases, args.size, args.granularity, bar.update)
    print(f"planar view variation {args.capture}: {len(train)} training views, {len(test)} held out, "
          f"{args.size}×{args.size} texture, granularity {args.granularity}")
    print(f"  {'method':10s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes':>9s}")
    for r in rows:
        print(f"  {r['method']:10s} {r['psnr']:8.2f} {r['ssim']:7.4f} {r['bytes']:9d}")
    if args.output is not None:
        names = [capture.images[i].name for i in test]
        picks = sorted(set(np.round(np.linspace(0, len(test) - 1, min(EXAMPLE_VIEWS, len(test)))).astype(int)))
        dt = rows[len(bases) - 1]["method"]
        strip = np.concatenate([np.concatenate([capture.image(test[k])[..., :3], renders[dt][k], renders["flat"][k]],
                                               axis=1) for k in picks])
        with atomic_path(args.output) as tmp:
            tmp.mkdir()
            (tmp / "planar_eval.json").write_text(json.dumps(
                {"capture": str(args.capture), "train": len(train), "test": names, "texture_size": args.size,
                 "granularity": args.granularity, "methods": rows}, indent=1))
            plot_psnr_vs_size(rows, tmp / "planar_eval.png", f"planar view variation: {args.capture.name}", "bytes",
                              "model size (bytes: 8-bit planes + float16 LUT)")
            write_png(tmp / "planar_views.png", strip)
        print(f"  wrote planar_eval.json, planar_eval.png and planar_views.png (photo | {dt} | flat) to "
              f"{args.output}")
    return 0
