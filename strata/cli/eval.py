"""``strata eval views CAPTURE``: held-out-view quality of captured models (thesis §6.1.2).

``--holdout K`` splits the capture into rotating folds of K views spread over it (``--folds F`` runs the
first F). For each fold, the hull, atlas, warped views and models are built from the other views only. With
``MODEL.glb --test TEST_CAMERAS.json``, the named views (native cameras.json entries, their ``file`` in the
capture) are held out. The model's own mesh and texture are scored, and the baselines are built on that mesh
from the remaining views. Prints PSNR, SSIM (inside the photos' silhouettes) and bytes for the dynamic texture
at each ``--bases`` size, the flat texture and VDTM. With ``-o DIR`` it writes views_eval.json, a PSNR-vs-bytes
plot and side-by-side pictures (photo | each method).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from strata.capture.formats import load_capture
from strata.cli.capture import StageBars, add_capture_options, config_of, silhouettes
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, capture_inputs, plan
from strata.cli.relight import parse_basis
from strata.cli.render import read_cameras
from strata.core import fields
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.outputs import atomic_path
from strata.core.profile import StageLog
from strata.eval.plots import plot_psnr_vs_size
from strata.eval.relight import folds
from strata.eval.views import AUTO, DEFAULT_BASES, Size, merge, methods_for, score_views, summarize
from strata.exchange.model_file import read_model_glb
from strata.model.capture_model import capture_surfaces, texture_views
from strata.model.exposure import corrected, estimate_exposure
from strata.model.texture_warp import WarpConfig, warp_views
from strata.render.preview import contact_sheet
from strata.render.scene import GRANULARITIES

PICTURES = 3


def parse_bases(text: str) -> tuple[Size, ...]:
    """``Y,U,V[/F]:…``: basis sizes, each with its chroma factor F where given; ``auto``: what strata capture
    chooses."""
    sizes: list[Size] = []
    for part in filter(None, text.split(":")):
        if part == AUTO:
            sizes.append(AUTO)
            continue
        counts, slash, factor = part.partition("/")
        if slash and factor not in ("1", "2"):
            raise argparse.ArgumentTypeError(f"expected a chroma factor of 1 or 2 after '/', got {part!r}")
        basis = parse_basis(counts)
        if basis == "auto":
            raise argparse.ArgumentTypeError(f"expected three whole numbers Y,U,V, got {counts!r}")
        sizes.append(basis + ((int(factor),) if slash else ()))
    return tuple(sizes)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("eval", help="evaluate models: held-out views (views)",
                                   description="Evaluate captured models against photos they were not built from.")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    views = actions.add_parser("views", help="held-out-view PSNR/SSIM/bytes of DT, flat texture and VDTM",
                               description=__doc__.splitlines()[0].replace("``", ""))
    views.add_argument("capture", metavar="CAPTURE", type=Path)
    views.add_argument("model", metavar="MODEL.glb", type=Path, nargs="?", help="a model built by strata capture "
                       "(with --test)")
    split = views.add_mutually_exclusive_group(required=True)
    split.add_argument("--holdout", type=int, metavar="K", help="rotating folds of K held-out views")
    split.add_argument("--test", type=Path, metavar="TEST_CAMERAS.json", help="the held-out views (with MODEL)")
    views.add_argument("--folds", type=int, metavar="F", help="run only the first F folds")
    views.add_argument("--bases", type=parse_bases, default=DEFAULT_BASES, metavar="Y,U,V[/F]:…",
                       help="dynamic-texture sizes, each with its chroma factor F (1 or 2; default --chroma-factor), "
                            "or auto (what strata capture chooses for the training views), e.g. "
                            "auto:16,8,8:16,4,4/2 (default 4,2,2:8,4,4:auto)")
    views.add_argument("--granularity", choices=GRANULARITIES, default="object",
                       help="where the dynamic texture takes its view direction (default object: as it was fitted, "
                            "one direction per photo)")
    views.add_argument("-o", "--output", type=Path, metavar="DIR", help="folder for the table, plot and pictures")
    add_overwrite_option(views)
    add_capture_options(views)
    views.set_defaults(func=run_views)


def _held_out_folds(args: argparse.Namespace, capture) -> list[np.ndarray]:
    if args.holdout is not None:
        if args.model is not None:
            raise InputError("MODEL", "model", "--holdout builds its own models; give MODEL with --test")
        if not 1 <= args.holdout < len(capture):
            raise InputError("--holdout", "holdout", f"must be between 1 and {len(capture) - 1}")
        chosen = folds(len(capture), args.holdout)
        if args.folds is None:
            return chosen
        return chosen[:fields.integer(args.folds, "--folds", "folds", minimum=1, maximum=len(chosen))]
    if args.model is None:
        raise InputError("--test", "model", "--test scores a built MODEL.glb: give it before --test")
    if args.folds is not None:
        raise InputError("--folds", "folds", "--folds picks among the --holdout folds; --test holds out one set")
    names = [c.name for c in capture.cameras]
    held = []
    for camera in read_cameras(args.test):
        if camera.name not in names:
            raise InputError(args.test, f"{camera.name}.file", f"no such view in {args.capture}")
        held.append(names.index(camera.name))
    return [np.array(held)]


def run_views(args: argparse.Namespace) -> int:
    if args.output is not None:
        plan(args, [Output(args.output, FOLDER)], [*capture_inputs(args.capture), args.model, args.test, args.masks])
    capture = load_capture(args.capture)
    config = config_of(args)
    held_folds = _held_out_folds(args, capture)
    masks = silhouettes(capture, args)
    model = read_model_glb(args.model) if args.model is not None else None
    total, pictures, log = {}, [], StageLog()
    for k, held in enumerate(tqdm(held_folds, desc="folds", unit="fold", disable=None)):
        train = np.setdiff1d(np.arange(len(capture)), held)
        cams, train_masks = [capture.cameras[i] for i in train], [masks[i] for i in train]

        def photo(j: int, train=train) -> np.ndarray:
            return capture.image(int(train[j]))[..., :3]

        bars = StageBars()
        try:
            if model is None:
                mesh, full = capture_surfaces(cams, train_masks, config, log, bars, capture.source, photo)
                atlas, views, _, displacement = texture_views(mesh, photo, train_masks, cams, config, log, bars,
                                                              high=full if config.meso else None)
                mesh = atlas.mesh
            else:
                mesh, displacement = model.mesh, None
                views = warp_views(photo, train_masks, cams, mesh, model.texture.size,
                                   _texel_density(mesh, model.texture.size), WarpConfig(), None)
                if config.exposure:
                    views = corrected(views, estimate_exposure(views))
        finally:
            bars.close()
        methods = methods_for(views, mesh, args.bases, args.missing, model, args.granularity, args.camera_space,
                              displacement, args.chroma_factor)
        scores, tiles = score_views(methods, [capture.cameras[i] for i in held], [capture.image(i) for i in held],
                                    [masks[i] for i in held], keep=PICTURES if k == 0 else 0)
        merge(total, scores)
        pictures += tiles
        names = [m.name for m in methods]
    rows = summarize(total)
    print(f"held-out views of {args.capture}: {rows[0]['views']} views in {len(held_folds)} fold(s)")
    print(f"  {'method':19s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes':>11s}")
    for r in rows:
        print(f"  {r['method']:19s} {r['psnr']:8.2f} {r['ssim']:7.4f} {r['bytes']:11d}")
    if args.output is not None:
        _write_outputs(args.output, rows, pictures, names, str(args.capture))
    return 0


def _texel_density(mesh, size: tuple[int, int]) -> float:
    """Texels per unit length of an atlased mesh: √(UV area in texels / surface area)."""
    p, f, uv = mesh.positions.astype(np.float64), mesh.faces, mesh.uvs.astype(np.float64) * [size[1], size[0]]
    area = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1).sum()
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    texels = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]).sum()
    return float(np.sqrt(texels / area))


def _write_outputs(out: Path, rows: list[dict], pictures: list[list[np.ndarray]], names: list[str],
                   title: str) -> None:
    with atomic_path(out) as tmp:
        tmp.mkdir()
        (tmp / "views_eval.json").write_text(json.dumps(rows, indent=1))
        plot_psnr_vs_size(rows, tmp / "views_eval.png", f"held-out views: {Path(title).name}", "bytes",
                          "bytes kept (beyond the mesh)", log_x=True)
        if pictures:
            scale = min(1.0, 320 / max(pictures[0][0].shape[:2]))
            tiles = [np.asarray(Image.fromarray(t).resize((round(t.shape[1] * scale), round(t.shape[0] * scale)),
                                                          Image.BILINEAR)) for row in pictures for t in row]
            write_png(tmp / "views_pictures.png", contact_sheet(tiles, cols=len(pictures[0])))
            (tmp / "views_pictures.txt").write_text("columns: photo | " + " | ".join(names) + "\n")
    print(f"  wrote {out / 'views_eval.json'}, views_eval.png and views_pictures.png")
