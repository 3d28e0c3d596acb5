"""Benchmark: marching-intersections visual hull (``method="mi"``) vs dense voxel carving (``"voxel"``).

Both methods run through :func:`strata.capture.hull.visual_hull` on the same silhouettes, the same views and
the same bounding box (computed once per worker from the chosen views with
:func:`strata.capture.bbox.silhouette_bbox`, outside the timed call, so the box's linear programs are counted
for neither method). Machines are noisy, so the numbers that matter are the ratios voxel/MI measured in the
same run, never absolute timings.

Method. Every (method, N) runs in a fresh ``python bench/hull.py --worker SPEC`` subprocess, so its peak memory
is its own. The worker imports Strata, loads the masks, computes the box, then warms numba's caches with one
tiny hull of the same method (N=16 on 2 views), so neither compilation nor loading compiled code from the
cache is timed. It then resets the kernel's RSS high-water mark (``/proc/self/clear_refs``, where allowed),
reads its RSS, runs the hull, and reports

* the stage seconds of :class:`strata.capture.hull.HullResult` (carve, surface; total = the whole call,
  including the cheap check of the given box),
* peak memory = ``getrusage(RUSAGE_SELF).ru_maxrss`` after the call minus the RSS just before it (if the
  high-water mark could not be reset the peak includes anything before the call and is an upper bound; the
  output says so),
* ``structure_mb`` (the intervals of MI, the N³ occupancy array of voxel carving) and the face count.

Extrapolation. Dense voxel carving projects every one of the N³ samples into every view, one view after
another, with no skipping, so its carve stage is exactly linear in the number of views. With
``--voxel-views K2`` the voxel run at the top resolution carves only K2 of the K views (evenly spaced among
them); the per-view time is the mean of the gaps between the carve's per-view progress calls (the first
view excluded, since it also pays for allocating the occupancy array), and the carve time for K views is
the measured carve time + (K − K2) × per-view time. The surface stage (marching cubes over the whole N³
volume, whose cost hardly depends on the shape) is measured for real on that subset's occupancy, and so is
peak memory, which for voxel carving is set by N alone (the occupancy and its padded float copy). The faces
of such a run are those of the K2-view hull. When a lower resolution is also run, the same extrapolation is
checked there against a real K-view run and its error printed.

With ``--faces F`` each worker also decimates the hull to F faces as ``strata hull --faces F`` does, inside
the timed and memory-measured region: MI makes its surface in slabs, each decimated as it is made
(:func:`strata.cli.hull.slab_reducer`, inside ``surface s``), then the joined slabs are decimated to F
(``decim s``); voxel decimates its whole surface (``decim s``). Total and peak then cover hull and
decimation, as the whole command would (without its imports and mask decoding). The decimation of a voxel
run on K2 views decimates the K2-view hull.

Outputs: a table per N, the ratios voxel/MI for time and memory, the target line, ``bench/out/hull.png``
(time and memory vs N) and, with ``--json``, every number.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from workers import REPO, peak_rss_mb, rss_mb, run_child, spawn

from strata.core.profile import reset_peak_rss

DEFAULT_DATA = (REPO / ".." / "shared" / "data" / "nerf_synthetic_lego_train").resolve()
OUT_DIR = REPO / "bench" / "out"
RESULT_MARK = "HULL_BENCH_RESULT "
WARM_N, WARM_VIEWS = 16, 2
TARGET_TIME, TARGET_MEMORY = 20.0, 30.0  # the hulls alone (issue 2)
# With --faces, hull and decimation together (issue 19): ratios, and MI's own seconds.
FACES_TARGET_TIME, FACES_TARGET_MEMORY, FACES_TARGET_SECONDS = 8.0, 5.0, 6.0


# ---------------------------------------------------------------------------------------------------------
# Worker: one (method, N) in its own process.


def _run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    import gc

    import numpy as np

    from strata.capture.bbox import silhouette_bbox
    from strata.capture.formats import load_capture
    from strata.capture.hull import HullConfig, visual_hull

    capture = load_capture(spec["data"])
    views, carve_views = spec["views"], spec["carve_views"]
    masks = {i: capture.mask(i) for i in views}
    defaults = HullConfig()
    bbox = silhouette_bbox([capture.cameras[i] for i in views], [masks[i] for i in views], defaults.padding)
    cameras = [capture.cameras[i] for i in carve_views]
    carve_masks = [masks[i] for i in carve_views]
    del masks
    tolerance = spec["line_tolerance"]

    warm_config = HullConfig(resolution=WARM_N, method=spec["method"], bbox=bbox, line_tolerance=tolerance)
    reduce = None
    if spec.get("faces"):
        from strata.cli.hull import slab_reducer
        from strata.model.simplify import decimate

        reduce = slab_reducer(spec["faces"]) if spec["method"] == "mi" else None
        warm = visual_hull(cameras[:WARM_VIEWS], carve_masks[:WARM_VIEWS], warm_config, reduce=slab_reducer(20))
        decimate(warm.mesh.positions, warm.mesh.faces, 20)  # compile or load the decimation too
    else:
        visual_hull(cameras[:WARM_VIEWS], carve_masks[:WARM_VIEWS], warm_config)

    config = HullConfig(resolution=spec["n"], method=spec["method"], bbox=bbox, line_tolerance=tolerance)
    ticks: list[float] = []
    view_peaks: list[float] = []

    def progress() -> None:
        ticks.append(time.perf_counter())
        view_peaks.append(peak_rss_mb())

    gc.collect()
    reset = reset_peak_rss()
    rss_before = rss_mb()
    peak_before = peak_rss_mb()
    t0, cpu0 = time.perf_counter(), time.process_time()
    result = visual_hull(cameras, carve_masks, config, progress=progress, reduce=reduce)
    seconds = dict(result.seconds)
    faces = len(result.mesh.faces)
    if spec.get("faces"):
        t1 = time.perf_counter()
        faces = len(decimate(result.mesh.positions, result.mesh.faces, spec["faces"], in_parts=True)[1])
        seconds["decimate"] = time.perf_counter() - t1
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    peak_after = peak_rss_mb()
    gaps = np.diff(ticks)
    return {
        "method": spec["method"], "n": spec["n"], "views": len(views), "carve_views": len(carve_views),
        "seconds": seconds, "wall_s": wall, "cpu_s": cpu, "full_faces": len(result.mesh.faces),
        "view_seconds": [float(g) for g in gaps],
        "rss_before_mb": rss_before, "peak_before_mb": peak_before, "peak_rss_mb": peak_after,
        "carve_peak_delta_mb": (max(view_peaks) if view_peaks else peak_before) - rss_before,
        "peak_delta_mb": peak_after - rss_before, "peak_reset": reset,
        "structure_mb": result.structure_mb, "faces": faces, "vertices": len(result.mesh.positions),
        "interpolated_vertices": result.interpolated_vertices,
    }


# ---------------------------------------------------------------------------------------------------------
# Driver.


def _extrapolate(run: dict[str, Any], views: int) -> dict[str, Any]:
    """Voxel run on K2 of K views → carve time for K views, linear in views (see the module docstring)."""
    measured = run["seconds"]["carve"]
    gaps = run["view_seconds"]
    per_view = sum(gaps) / len(gaps) if gaps else measured / run["carve_views"]
    carve = measured + (views - run["carve_views"]) * per_view
    seconds = {**run["seconds"], "carve": carve}
    return {**run, "seconds": seconds, "wall_s": sum(seconds.values()), "extrapolated": True,
            "cpu_s": run["cpu_s"] + carve - measured,  # the views not carved, at the measured views' pace
            "measured_carve_s": measured, "per_view_s": per_view, "views": views}


def _evenly_spaced(count: int, k: int) -> list[int]:
    """k indices evenly spaced over range(count), starting at 0."""
    return sorted({int(i * count / k) for i in range(k)})


def _parse_ints(text: str) -> list[int]:
    return [int(t) for t in text.split(",") if t.strip()]


def _ratio(x: float) -> str:
    return f"{x:.2f}" if x < 10 else f"{x:.1f}"


def _fmt_row(label: str, run: dict[str, Any]) -> str:
    s = run["seconds"]
    star = "*" if run.get("extrapolated") else " "
    faces = f"{run['faces']:,}" + ("†" if run["carve_views"] != run["views"] else " ")
    carve_mb, peak_mb = max(0.0, run["carve_peak_delta_mb"]), max(0.0, run["peak_delta_mb"])
    return (f"  {label:<6} {s['carve']:>9.2f}{star} {s['surface']:>9.2f} {s.get('decimate', 0.0):>9.2f} "
            f"{run['wall_s']:>9.2f}{star} {run.get('cpu_s', 0.0):>9.2f} "
            f"{carve_mb:>9.1f} {peak_mb:>9.1f} {run['structure_mb']:>9.1f} {faces:>12}")


def _print_table(n: int, runs: dict[str, dict[str, Any]]) -> dict[str, float] | None:
    print(f"\nN = {n}")
    print(f"  {'method':<6} {'carve s':>10} {'surface s':>9} {'decim s':>9} {'total s':>10} {'CPU s':>9} "
          f"{'carve ΔMB':>9} {'peak ΔMB':>9} {'struct MB':>9} {'faces':>12}")
    for method in ("mi", "voxel"):
        if method in runs:
            print(_fmt_row(method, runs[method]))
    if "mi" not in runs or "voxel" not in runs:
        if "voxel" not in runs:
            print("  (MI only: no voxel run at this resolution)")
        return None
    mi, vx = runs["mi"], runs["voxel"]
    ratios = {
        "time": vx["wall_s"] / mi["wall_s"],
        "carve": vx["seconds"]["carve"] / mi["seconds"]["carve"],
        "surface": vx["seconds"]["surface"] / mi["seconds"]["surface"],
        "memory": vx["peak_delta_mb"] / mi["peak_delta_mb"],
        "structure": vx["structure_mb"] / mi["structure_mb"],
    }
    print(f"  voxel/mi: time {ratios['time']:.2f}× (carve {ratios['carve']:.2f}×, surface {ratios['surface']:.2f}×), "
          f"peak memory {ratios['memory']:.2f}×, structure {ratios['structure']:.2f}×")
    return ratios


def _plot(results: dict[int, dict[str, dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.2))
    all_ns = sorted(results)
    for method, color, label in (("mi", "tab:blue", "marching intersections"), ("voxel", "tab:red", "voxel carving")):
        ns = sorted(n for n in results if method in results[n])
        if not ns:
            continue
        runs = [results[n][method] for n in ns]
        ax_t.plot(ns, [r["wall_s"] for r in runs], "-", color=color, label=label)
        ax_m.plot(ns, [max(0.1, r["peak_delta_mb"]) for r in runs], "-", color=color, label=label)
        for n, r in zip(ns, runs, strict=True):
            face = "none" if r.get("extrapolated") else color
            ax_t.plot([n], [r["wall_s"]], "o", color=color, markerfacecolor=face)
            ax_m.plot([n], [max(0.1, r["peak_delta_mb"])], "o", color=color, markerfacecolor=face)
    for ax, title, unit in ((ax_t, "time (whole hull call)", "seconds"), (ax_m, "peak memory (ΔRSS)", "MiB")):
        ax.set_xscale("log", base=2)
        ax.set_xticks(all_ns, [str(n) for n in all_ns])
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_xlabel("N (samples / rays per axis)")
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    ax_t.text(0.02, 0.02, "open marker: carve extrapolated in views", transform=ax_t.transAxes, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _probe(data: Path) -> dict[str, Any]:
    """View count of the capture and HullConfig's defaults, asked of a subprocess.

    The driver itself never imports numpy or Strata: a child's ru_maxrss starts at its parent's high-water
    mark (the kernel carries it over the exec), so the parent is kept small.
    """
    return run_child(__file__, ["--probe", str(data)], RESULT_MARK, f"reading the capture {data}")


def _run_probe(data: str) -> dict[str, Any]:
    import numba

    from strata.capture.formats import load_capture
    from strata.capture.hull import HullConfig

    return {"views": len(load_capture(data)), "line_tolerance": HullConfig().line_tolerance,
            "numba_threads": numba.config.NUMBA_NUM_THREADS}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Benchmark the marching-intersections visual hull against dense voxel "
                                "carving on one capture: time and peak memory per resolution, as ratios voxel/MI.",
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Ratios are voxel/MI measured in this run; see the module docstring for "
                                       "how peak memory is measured and how --voxel-views extrapolates.")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="capture folder (default: %(default)s)")
    p.add_argument("--views", type=int, default=36, help="number of views, evenly spaced over the capture "
                   "(default: %(default)s)")
    p.add_argument("--resolutions", type=_parse_ints, default=[128, 256, 512],
                   help="comma-separated N for both methods (default: 128,256,512)")
    p.add_argument("--methods", type=lambda t: [m.strip() for m in t.split(",") if m.strip()],
                   default=["mi", "voxel"], help="comma-separated methods (default: mi,voxel)")
    p.add_argument("--voxel-views", type=int, default=None, metavar="K2",
                   help="carve voxels at the top resolution on K2 of the views only and extrapolate the carve "
                        "time linearly to all views (default: all views, nothing extrapolated)")
    p.add_argument("--extra", type=_parse_ints, default=[], help="comma-separated N run for MI only (e.g. 1024)")
    p.add_argument("--faces", type=int, default=None, metavar="F",
                   help="also decimate each hull to F faces inside the measurement, as strata hull --faces does")
    p.add_argument("--line-tolerance", type=float, default=None,
                   help="MI line-cache tolerance in pixels (default: HullConfig's)")
    p.add_argument("--repeats", type=int, default=1, metavar="R",
                   help="run each (method, N) R times, each in a fresh process, and keep the fastest (default: 1)")
    p.add_argument("--json", type=Path, default=OUT_DIR / "hull.json", metavar="OUT.json",
                   help="write every number here (default: %(default)s)")
    p.add_argument("--plot", type=Path, default=OUT_DIR / "hull.png", help="PNG plot (default: %(default)s)")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--probe", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker is not None:
        print(RESULT_MARK + json.dumps(_run_worker(json.loads(args.worker))), flush=True)
        return
    if args.probe is not None:
        print(RESULT_MARK + json.dumps(_run_probe(args.probe)), flush=True)
        return

    for m in args.methods:
        if m not in ("mi", "voxel"):
            p.error(f"unknown method {m!r}")
    data = args.data.resolve()
    probe = _probe(data)
    total = probe["views"]
    if not 1 <= args.views <= total:
        p.error(f"--views must be in 1..{total}")
    views = _evenly_spaced(total, args.views)
    k2 = args.voxel_views if args.voxel_views is not None and args.voxel_views < len(views) else None
    if k2 is not None and k2 < 2:
        p.error("--voxel-views must be at least 2 (the per-view time needs two views)")
    if args.line_tolerance is None:
        args.line_tolerance = probe["line_tolerance"]
    resolutions = sorted(set(args.resolutions))
    extra = sorted(set(args.extra) - set(resolutions)) if "mi" in args.methods else []
    top = resolutions[-1] if resolutions else None
    subset = [views[i] for i in _evenly_spaced(len(views), k2)] if k2 is not None else views
    check_n = resolutions[-2] if k2 is not None and len(resolutions) >= 2 and "voxel" in args.methods else None

    print("Visual hull benchmark: marching intersections (mi) vs dense voxel carving (voxel)")
    print(f"data {data}, {len(views)} of {total} views evenly spaced (first {views[:6]}...), "
          f"MI line tolerance {args.line_tolerance} px")
    print(f"python {platform.python_version()}, {os.cpu_count()} CPUs, numba threads "
          f"{probe['numba_threads']}; each run in a fresh process, numba warmed first "
          f"(N={WARM_N} on {WARM_VIEWS} views, not timed); box computed once per run outside the timing")
    print("load average at start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))

    def spec(method: str, n: int, carve_views: list[int]) -> dict[str, Any]:
        return {"data": str(data), "method": method, "n": n, "views": views, "carve_views": carve_views,
                "line_tolerance": args.line_tolerance, "faces": args.faces}

    jobs: list[tuple[str, int, list[int]]] = []
    for n in resolutions:
        for m in args.methods:
            jobs.append((m, n, subset if (m == "voxel" and n == top and k2 is not None) else views))
    for n in extra:
        jobs.append(("mi", n, views))
    if check_n is not None:
        jobs.append(("voxel", check_n, subset))

    results: dict[int, dict[str, dict[str, Any]]] = {}
    check_run: dict[str, Any] | None = None
    t_start = time.perf_counter()
    for m, n, cv in jobs:
        sys.stderr.write(f"  running {m:<5} N={n:<5} on {len(cv)} views ... ")
        sys.stderr.flush()
        t0 = time.perf_counter()
        tries = [spawn(__file__, spec(m, n, cv), RESULT_MARK, f"{m} N={n}") for _ in range(max(1, args.repeats))]
        run = min(tries, key=lambda r: r["wall_s"])
        run["repeat_walls_s"] = [r["wall_s"] for r in tries]
        sys.stderr.write(f"{time.perf_counter() - t0:.1f} s\n")
        if m == "voxel" and n == check_n and len(cv) < len(views):
            check_run = _extrapolate(run, len(views))
            continue
        if len(cv) < len(views):
            run = _extrapolate(run, len(views))
        results.setdefault(n, {})[m] = run

    ratios: dict[int, dict[str, float]] = {}
    for n in sorted(results):
        r = _print_table(n, results[n])
        if r is not None:
            ratios[n] = r
    print("\ntotal = the whole visual_hull call (box check + carve + surface); peak ΔMB = ru_maxrss after the "
          "call − RSS just before it;\ncarve ΔMB = the same at the end of the carve stage; struct MB = intervals (MI) "
          "or occupancy (voxel)")
    if args.repeats > 1:
        print(f"each row is the fastest of {args.repeats} runs (each in a fresh process)")
    if not all(run["peak_reset"] for rs in results.values() for run in rs.values()):
        print("note: the RSS high-water mark could not be reset in some runs; their peak ΔMB is an upper bound")
    if k2 is not None and top in results and "voxel" in results[top]:
        vx = results[top]["voxel"]
        print(f"* voxel at N={top}: carve measured on {k2} of the {len(views)} views "
              f"({vx['measured_carve_s']:.2f} s, {vx['per_view_s']:.3f} s/view) and extrapolated linearly to "
              f"{len(views)} views: measured + ({len(views)} − {k2}) × per-view time; surface and memory measured "
              f"on the {k2}-view occupancy")
        print(f"† faces of the {k2}-view hull")
    check: dict[str, Any] | None = None
    if check_run is not None and check_n in results and "voxel" in results[check_n]:
        real = results[check_n]["voxel"]["seconds"]["carve"]
        pred = check_run["seconds"]["carve"]
        check = {"n": check_n, "predicted_carve_s": pred, "measured_carve_s": real,
                 "error": pred / real - 1.0, "run": check_run}
        print(f"extrapolation check at N={check_n}: carve on {k2} views extrapolated to {len(views)} = {pred:.2f} s, "
              f"measured on {len(views)} = {real:.2f} s (error {100 * (pred / real - 1):+.1f}%)")
    for n in extra:
        if n in results:
            mi = results[n]["mi"]
            print(f"MI at {n} (MI only): {mi['wall_s']:.2f} s (carve {mi['seconds']['carve']:.2f}, surface "
                  f"{mi['seconds']['surface']:.2f}), peak {mi['peak_delta_mb']:.1f} MB, structure "
                  f"{mi['structure_mb']:.1f} MB, {mi['faces']:,} faces")

    print("load average at end: {:.2f} {:.2f} {:.2f} (other work on the machine skews both methods)".format(
        *os.getloadavg()))
    target: dict[str, Any] | None = None
    if top in ratios:
        rt, rm = ratios[top]["time"], ratios[top]["memory"]
        time_target, memory_target = (FACES_TARGET_TIME, FACES_TARGET_MEMORY) if args.faces else \
            (TARGET_TIME, TARGET_MEMORY)
        mi_seconds = results[top]["mi"]["wall_s"]
        met = rt >= time_target and rm >= memory_target and (not args.faces or mi_seconds <= FACES_TARGET_SECONDS)
        seconds = f", MI {mi_seconds:.1f} s (≤ {FACES_TARGET_SECONDS:.0f} s)" if args.faces else ""
        extrap = f"; voxel carve extrapolated from {k2} views" if k2 is not None else ""
        print(f"\nMI at {top}: {_ratio(rt)}× faster, {_ratio(rm)}× less memory than voxel at {top} "
              f"(target ≥ {time_target:.0f}×, ≥ {memory_target:.0f}×{seconds}: {'met' if met else 'NOT met'}{extrap})")
        target = {"n": top, "time_ratio": rt, "memory_ratio": rm, "time_target": time_target,
                  "memory_target": memory_target, "met": met}

    if args.plot is not None:
        _plot(results, args.plot)
        print(f"plot: {args.plot}")
    if args.json is not None:
        doc = {"data": str(data), "views": views, "voxel_views": subset if k2 is not None else None,
               "line_tolerance": args.line_tolerance, "python": platform.python_version(),
               "cpus": os.cpu_count(), "warmup": {"n": WARM_N, "views": WARM_VIEWS},
               "runs": [run for n in sorted(results) for run in results[n].values()],
               "ratios_voxel_over_mi": {str(n): r for n, r in ratios.items()},
               "extrapolation_check": check, "target": target,
               "bench_seconds": time.perf_counter() - t_start}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
