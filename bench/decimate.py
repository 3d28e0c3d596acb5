"""Decimation of visual hulls: Strata's manifold-keeping quadric collapse against the libraries that do it.

For the demo object's hull (N=192) and, where ../shared/data is present, the dino (recipe masks) and lego
(alpha) hulls at N=256 (``--hulls``: ``name:N[:views]``, e.g. ``lego:512:40``, the hull of ``strata hull
--resolution 512`` on 40 evenly spaced views), each decimated to 2k, 10k and 50k faces (``--targets``) by every
candidate that is installed: wall and CPU time, peak memory above the RSS before the call, faces reached,
watertightness (trimesh), non-manifold edges (edges of more than two faces, our own check), Euler
characteristic, volume IoU against the full surface, and the mean and 99th-percentile distance from 3000 of
the full surface's vertices to the result (exact closest points), in units of 10⁻⁴ of the box diagonal.
Candidates: ours (``strata``), ours keeping the genus and every piece (``strata-genus``: no handle cuts, no
speck removal), and the libraries, which are not Strata dependencies; install them to include them:
fast-simplification (Fast-Quadric-Mesh-Simplification), pyfqmr (the same algorithm, another binding),
meshoptimizer (the PyPI wrapper of zeux's simplifier, whose collapses keep vertices in place).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
from workers import rss_mb

from strata.capture.formats import load_capture
from strata.capture.hull import HullConfig, visual_hull
from strata.capture.segment import threshold_recipe
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.eval.volume import volume_iou
from strata.model.displacement_bake import nonmanifold_edges, surface_distance
from strata.model.simplify import decimate
from strata.synthetic.turntable import write_synthetic_capture

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
FOLDERS = {"dino": "middlebury_dinoSparseRing", "lego": "nerf_synthetic_lego_train"}


def _optional(module: str):
    try:
        return importlib.import_module(module)
    except ImportError:  # a baseline that is not installed is left out
        return None


def _fast_simplification(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    return _optional("fast_simplification").simplify(v, f, target_reduction=1 - target / len(f))


def _pyfqmr(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    simplifier = _optional("pyfqmr").Simplify()
    simplifier.setMesh(v, f)
    simplifier.simplify_mesh(target_count=target, preserve_border=True, verbose=False)
    v2, f2, _ = simplifier.getMesh()
    return v2, f2


def _meshoptimizer(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    meshopt = _optional("meshoptimizer")
    indices = np.ascontiguousarray(f, dtype=np.uint32).ravel()
    out = np.empty_like(indices)
    # the error bound is relative to the mesh's extent: 1 lets the face target alone decide where it stops
    count = meshopt.simplify(out, indices, np.ascontiguousarray(v, dtype=np.float32), target_index_count=3 * target,
                             target_error=1.0)
    kept = out[:count].reshape(-1, 3).astype(np.int64)
    used = np.zeros(len(v), dtype=bool)
    used[kept.ravel()] = True  # it keeps the input's vertex array: drop the vertices no face uses
    return np.asarray(v)[used], (np.cumsum(used) - 1)[kept]


# name → (module it needs or None, decimate(vertices, faces, target faces) → (vertices, faces))
CANDIDATES: dict[str, tuple[str | None, Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray]]]] = {
    "strata": (None, decimate),
    "strata-genus": (None, lambda v, f, target: decimate(v, f, target, max_loop=0, speck=0)),
    "fast-simplification": ("fast_simplification", _fast_simplification),
    "pyfqmr": ("pyfqmr", _pyfqmr),
    "meshoptimizer": ("meshoptimizer", _meshoptimizer),
}


def _evenly_spaced(count: int, k: int | None) -> list[int]:
    return list(range(count)) if k is None or k >= count else sorted({int(i * count / k) for i in range(k)})


def hulls(data: Path, tmp: Path, specs: list[str]):
    """(label, hull) for each ``name:N[:views]`` spec whose capture is present."""
    for spec in specs:
        name, n, *views = spec.split(":")
        if name == "demo":
            capture = load_capture(write_synthetic_capture(tmp / "demo"))
        elif (data / FOLDERS[name]).is_dir():
            capture = load_capture(data / FOLDERS[name])
        else:
            print(f"{spec}: {data / FOLDERS[name]} is absent, left out")
            continue
        chosen = _evenly_spaced(len(capture), int(views[0]) if views else None)
        masks = [threshold_recipe(capture.image(i)) if name == "dino" else capture.mask(i) for i in chosen]
        yield (f"{name} N={n}, {len(chosen)} views",
               visual_hull([capture.cameras[i] for i in chosen], masks, HullConfig(resolution=int(n))))


def measure(method: Callable, v: np.ndarray, f: np.ndarray, target: int, full) -> dict:
    gc.collect()
    before = rss_mb()
    log = StageLog()  # resets the kernel's high-water mark first (ru_maxrss is never reset), then reads it
    cpu = time.process_time()
    with log.stage("decimate"):
        v2, f2 = method(v, f, target)
    cpu = time.process_time() - cpu
    seconds, peak = log.stages["decimate"]["seconds"], log.stages["decimate"]["peak_mb"] - before
    mesh = trimesh.Trimesh(v2, f2, process=False)
    mean, p99 = distance_to(full.positions, v2, f2)
    return {"seconds": seconds, "cpu_seconds": cpu, "peak_mb": peak, "faces": len(f2),
            "watertight": bool(mesh.is_watertight), "nonmanifold": nonmanifold_edges(np.asarray(f2)),
            "euler": int(mesh.euler_number), "iou": volume_iou(v2, f2, full.positions, full.faces),
            "distance": mean, "distance_p99": p99}


def distance_to(points: np.ndarray, v: np.ndarray, f: np.ndarray, samples: int = 3000) -> tuple[float, float]:
    """Mean and 99th percentile distance from ``samples`` of ``points`` to the mesh, per 10⁻⁴ box diagonal."""
    chosen = points[np.random.default_rng(0).choice(len(points), min(samples, len(points)), replace=False)]
    d = surface_distance(chosen, TriangleMesh(np.asarray(v), np.asarray(f)))
    scale = 1e4 / np.linalg.norm(points.max(axis=0) - points.min(axis=0))
    return float(d.mean() * scale), float(np.percentile(d, 99) * scale)


def row(m: dict) -> str:
    return (f"{m['seconds']:6.2f} s (CPU {m['cpu_seconds']:6.2f} s), {m['peak_mb']:6.0f} MB, {m['faces']:6d} faces, "
            f"watertight {'yes' if m['watertight'] else 'no '}, non-manifold edges {m['nonmanifold']:4d}, χ "
            f"{m['euler']:6d}, volume IoU {m['iou']:.4f}, distance mean {m['distance']:5.2f} p99 "
            f"{m['distance_p99']:6.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--targets", default="2000,10000,50000")
    parser.add_argument("--hulls", default="demo:192,dino:256,lego:256", help="name:N[:views], comma-separated "
                        "(names: demo, dino, lego)")
    parser.add_argument("--methods", default=",".join(CANDIDATES), help="candidates, comma-separated (ours first: "
                        "the others' time ratios are against it)")
    args = parser.parse_args()
    methods = {}
    for name in args.methods.split(","):
        module, method = CANDIDATES[name]
        if module is None or _optional(module) is not None:
            methods[name] = method
        else:
            print(f"{name}: not installed (pip install {name}), left out")
    box = trimesh.creation.icosphere(2)
    for method in methods.values():  # compile and load outside the timing
        method(np.asarray(box.vertices), np.asarray(box.faces), 100)
    with tempfile.TemporaryDirectory() as tmp:
        for label, hull in hulls(args.data, Path(tmp), args.hulls.split(",")):
            full = trimesh.Trimesh(hull.mesh.positions, hull.mesh.faces, process=False)
            print(f"{label}: {len(hull.mesh.faces)} faces, watertight {'yes' if full.is_watertight else 'no'}, "
                  f"non-manifold edges {nonmanifold_edges(hull.mesh.faces)}, Euler characteristic "
                  f"{full.euler_number}")
            for target in (int(t) for t in args.targets.split(",")):
                first = None
                for name, method in methods.items():
                    m = measure(method, hull.mesh.positions, hull.mesh.faces, target, hull.mesh)
                    first = first or m
                    print(f"  -> {target:6d} {name:20s} {row(m)}   (time {m['seconds'] / first['seconds']:.2f}× the "
                          f"first)")


if __name__ == "__main__":
    main()
