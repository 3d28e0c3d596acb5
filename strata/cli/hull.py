"""``strata hull CAPTURE -o OUT.ply``: the visual hull of a capture's silhouettes (thesis §3.2, §6.1.2).

Silhouettes come from the capture's masks, the images' alpha channel, or ``--masks DIR`` (as written by
``strata segment``). The hull is computed by marching intersections (default) or dense voxel carving, then
decimated to ``--faces`` by quadric edge collapse that keeps the mesh closed and manifold. With
``--faces`` the marching-intersections surface is made slab by slab, each slab decimated (its border kept)
as soon as it is made, so the full-resolution mesh is never held whole. Prints one
summary line: time, peak memory, faces, volume and whether the mesh is watertight.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from strata.capture.capture import with_mask_folder
from strata.capture.formats import load_capture
from strata.capture.hull import METHODS, HullConfig, visual_hull
from strata.cli.outputs import FILE, Output, add_overwrite_option, capture_inputs, plan
from strata.core.errors import InputError
from strata.exchange.mesh_file import MESH_SUFFIXES, write_mesh
from strata.model.simplify import decimate, decimate_piece

# With --faces, MI's slabs are decimated as they are made to this many times their share of the faces, and
# the joined surface to --faces.
SLAB_FACES_FACTOR = 16


def parse_bbox(text: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError("--bbox", "bounding box", f"expected x0,y0,z0,x1,y1,z1, got {text!r}") from None
    if values.shape != (6,) or not np.all(np.isfinite(values)) or not np.all(values[3:] > values[:3]):
        raise InputError("--bbox", "bounding box", f"expected six finite numbers with x0<x1, y0<y1, z0<z1: {text!r}")
    return values[:3], values[3:]


def slab_reducer(faces: int):
    """Decimation of one slab of the surface to ``SLAB_FACES_FACTOR`` × its share of ``faces``."""
    return lambda v, f, share: decimate_piece(v, f, max(4, round(SLAB_FACES_FACTOR * faces * share)))


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("hull", help="visual hull of a capture's silhouettes as a closed mesh",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("capture", metavar="CAPTURE", type=Path, help="capture folder (any supported layout)")
    parser.add_argument("-o", "--output", metavar="OUT", type=Path, required=True,
                        help=f"mesh file to write ({', '.join(MESH_SUFFIXES)})")
    add_overwrite_option(parser)
    parser.add_argument("--resolution", "-n", type=int, default=256, help="rays (MI) or samples (voxel) per axis")
    parser.add_argument("--method", choices=METHODS, default="mi",
                        help="mi: marching intersections; voxel: dense voxel carving baseline")
    parser.add_argument("--faces", type=int, default=None, help="decimate to about this many triangles")
    parser.add_argument("--bbox", type=parse_bbox, default=None, metavar="x0,y0,z0,x1,y1,z1",
                        help="box to carve (default: from the silhouettes and cameras)")
    parser.add_argument("--masks", type=Path, default=None, metavar="DIR", help="folder of silhouette masks")
    parser.add_argument("--line-tolerance", type=float, default=HullConfig.line_tolerance, metavar="PX",
                        help="MI line cache: rays whose image lines differ by less share one walk (0: exact)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(args.output, "-o", f"unknown mesh format; use one of {', '.join(MESH_SUFFIXES)}")
    if args.faces is not None and args.faces < 4:
        raise InputError("--faces", "faces", "must be at least 4")
    plan(args, [Output(args.output, FILE)], [*capture_inputs(args.capture), args.masks])
    capture = load_capture(args.capture)
    if args.masks is not None:
        capture = with_mask_folder(capture, args.masks)
    start = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        masks = list(tqdm(pool.map(capture.mask, range(len(capture))), total=len(capture), desc="silhouettes",
                          unit="view", leave=False, disable=None))
    config = HullConfig(resolution=args.resolution, method=args.method, bbox=args.bbox,
                        line_tolerance=args.line_tolerance)
    with tqdm(total=len(capture), desc=f"carving ({args.method}, N={args.resolution})", unit="view",
              leave=False, disable=None) as bar:
        result = visual_hull(capture.cameras, masks, config, bar.update, source=capture.source,
                             reduce=None if args.faces is None else slab_reducer(args.faces))
    vertices, faces = result.mesh.positions, result.mesh.faces
    streamed = args.faces is not None and args.method == "mi"  # the slabs came decimated: say so
    full_faces = f"{'slabs decimated to ' if streamed else ''}{len(faces)}"
    if args.faces is not None:
        vertices, faces = decimate(vertices, faces, args.faces, in_parts=True)
    write_mesh(args.output, vertices, faces)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    print(f"hull {args.output}: {time.perf_counter() - start:.2f} s, peak {result.peak_rss_mb:.0f} MB, "
          f"{len(faces)} faces (surface {full_faces}{'' if args.faces is None else f', target {args.faces}'}), "
          f"volume {mesh.volume:.6g}, "
          f"watertight {'yes' if mesh.is_watertight else 'no'}")
    return 0
