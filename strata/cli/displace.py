"""``strata displace HIGH.ply (--base LOW.ply | --faces F) -o MODEL.glb``: bake a displacement map (thesis §5).

The base is ``--base`` (a coarse mesh of the same object in the same frame; its own texture coordinates are
kept, otherwise it is atlased) or the high mesh decimated to ``--faces`` triangles. Every texel of the base's
atlas casts a line along the interpolated normal into the high mesh (at most ``--max-distance`` each way);
the model file holds the base mesh, the 16-bit displacement map, the normal map and per-triangle ranges
(docs/model_file.md, ``STRATA_displacement``). Prints the distance between the meshes, the bake time, the
fraction of texels hit, the displacement scale and the file size.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from strata.cli.outputs import FILE, Output, add_overwrite_option, plan
from strata.core import fields
from strata.core.errors import InputError
from strata.core.memory import check_fits
from strata.core.mesh import TriangleMesh
from strata.exchange.mesh_file import load_trimesh, texture_coordinates
from strata.exchange.model_file import write_displaced_glb
from strata.model.displacement_bake import BAKE_BYTES_PER_TEXEL, bake_displacement, nonmanifold_edges
from strata.model.simplify import decimate


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("displace", help="high-res mesh → base mesh + displacement map (.glb)",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("high", metavar="HIGH.ply", type=Path, help="the detailed mesh (PLY, OBJ, STL, …)")
    parser.add_argument("--base", type=Path, metavar="LOW.ply", help="the coarse base mesh")
    parser.add_argument("--faces", type=int, metavar="F", help="decimate the high mesh to F triangles for the base")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.glb")
    add_overwrite_option(parser)
    parser.add_argument("--texture", type=int, default=512, metavar="S", help="texture side in texels (default 512)")
    parser.add_argument("--max-distance", type=float, metavar="D",
                        help="longest displacement each way, model units (default: 5 %% of the high mesh's "
                             "diagonal, or 1.5 × the meshes' distance if larger)")
    parser.set_defaults(func=run)


def read_mesh(path: Path, option: str) -> TriangleMesh:
    """A triangle mesh file without its unreferenced vertices; texture coordinates (when stored) with glTF's
    top-left origin."""
    if not path.is_file():
        raise InputError(path, option, "not found")
    loaded = load_trimesh(path, option, "file")
    faces = np.asarray(loaded.faces)
    used = np.zeros(len(loaded.vertices), bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    uvs = texture_coordinates(loaded)
    return TriangleMesh(np.asarray(loaded.vertices)[used], remap[faces],
                        None if uvs is None else uvs[used]).validated(path)


def run(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".glb":
        raise InputError(args.output, "-o", "the model file must end in .glb")
    if (args.base is None) == (args.faces is None):
        raise InputError("--base", "base", "give --base LOW.ply or --faces F (one of them)")
    if args.texture < 16 or args.texture > 8192:
        raise InputError("--texture", "texture", f"expected 16…8192 texels, got {args.texture}")
    check_fits(args.texture**2 * BAKE_BYTES_PER_TEXEL, "--texture", "texture",
               f"baking a {args.texture}×{args.texture} texture (about {BAKE_BYTES_PER_TEXEL} bytes a texel)")
    if args.max_distance is not None:
        fields.number(args.max_distance, "--max-distance", "max_distance", positive=True)
    plan(args, [Output(args.output, FILE)], [args.high, args.base])
    high = read_mesh(args.high, "HIGH")
    if args.base is not None:
        base, base_source = read_mesh(args.base, "--base"), args.base
    else:
        if not 4 <= args.faces < len(high.faces):
            raise InputError("--faces", "faces", f"expected 4 … {len(high.faces) - 1} (the high mesh has "
                             f"{len(high.faces)}), got {args.faces}")
        bad = nonmanifold_edges(high.faces)
        if bad:
            raise InputError(args.high, "faces", f"the scan is not manifold ({bad} edges are shared by more than two "
                             "triangles), so no decimation of it is: give a manifold base mesh with --base LOW.ply")
        started = time.perf_counter()
        v, f = decimate(high.positions, high.faces, args.faces)
        base, base_source = TriangleMesh(v, f), f"{args.high} decimated to --faces {args.faces}"
        print(f"decimated {len(high.faces)} → {len(f)} faces in {time.perf_counter() - started:.2f} s")
    dmap = bake_displacement(high, base, args.texture, args.max_distance, print, args.high, base_source)
    write_displaced_glb(args.output, dmap)
    d = np.abs(dmap.height)
    h, w = dmap.size
    print(f"baked {w}×{h} texels onto {len(dmap.base.faces)} faces in {dmap.bake_seconds:.2f} s: "
          f"{100 * dmap.hit_fraction:.2f} % of surface texels hit the high mesh (the rest filled from the nearest)")
    print(f"scale {dmap.scale:.4g} (|d| median {np.median(d):.3g}, 99th percentile {np.percentile(d, 99):.3g}), "
          f"base → high distance {dmap.distance:.4g}")
    print(f"model {args.output}: {args.output.stat().st_size} bytes")
    return 0
