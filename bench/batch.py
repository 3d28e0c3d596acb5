"""`strata batch` on Dask against the sequential loop, in the same run (issue 19: 2 workers ≤ 0.6× the loop).

Writes one small synthetic turntable capture and copies it into a collection of ``--objects`` captures, then
times, each as its own whole process (interpreter start, imports, numba cache loads, the cluster's start):

- ``strata batch --workers 0``: the same objects one after the other in one process, with numba's default
  threads and with ``NUMBA_NUM_THREADS=1`` (the baseline is the faster);
- a shell-script loop: one ``strata capture`` process per object, what the batch replaces;
- ``strata batch --workers W`` for each W of ``--workers`` (default 2): a local Dask cluster.

Prints seconds and the ratio of each to the baseline, and the batch's own summary table of the last run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from strata.synthetic.turntable import write_synthetic_capture

STRATA = [sys.executable, "-m", "strata"]
OUT = Path(__file__).resolve().parent / "out"


def timed(argv: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=None if env is None else {**os.environ, **env})
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(f"{' '.join(argv[2:5])} … failed (exit {proc.returncode})")
    return seconds, proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--views", type=int, default=24)
    parser.add_argument("--size", type=int, default=96, help="image side in pixels")
    parser.add_argument("--workers", default="2", help="comma-separated worker counts")
    parser.add_argument("--capture-options", default="--resolution 64 --faces 1000 --texture 128 --no-mvs",
                        help="options every capture gets")
    parser.add_argument("--no-shell-loop", dest="shell_loop", action="store_false")
    args = parser.parse_args()
    options = args.capture_options.split()
    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory(dir=OUT) as tmp:
        tmp = Path(tmp)
        one = write_synthetic_capture(tmp / "one", views=args.views, size=(args.size, args.size))
        coll = tmp / "collection"
        for k in range(args.objects):
            shutil.copytree(one, coll / f"object_{k:03d}")
        print(f"{args.objects} captures of {args.views} views, {args.size}² pixels; capture options: "
              f"{' '.join(options)}")
        # the first command fills numba's cache, so that no timed run compiles
        timed([*STRATA, "capture", str(one), "-o", str(tmp / "warm.glb"), *options])

        # The loop twice: with numba's default threads (every core) and with one. On a small, shared machine one
        # thread can be much faster (threads waiting for a descheduled sibling), and each Dask worker gets
        # cores // workers threads, so the baseline is the faster of the two.
        rows = []
        for threads in (None, "1"):
            seconds, _ = timed([*STRATA, "batch", str(coll), "-o", str(tmp / f"seq{threads}"), "--workers", "0",
                                *options], None if threads is None else {"NUMBA_NUM_THREADS": threads})
            rows.append((f"batch --workers 0 (sequential, one process), numba threads {threads or 'default'}",
                         seconds))
        base = min(seconds for _, seconds in rows)
        if args.shell_loop:
            start = time.perf_counter()
            for obj in sorted(coll.iterdir()):
                timed([*STRATA, "capture", str(obj), "-o", str(tmp / "loop" / f"{obj.name}.glb"), *options])
            rows.append(("loop of strata capture processes", time.perf_counter() - start))
        report = ""
        for workers in (int(w) for w in args.workers.split(",")):
            seconds, report = timed([*STRATA, "batch", str(coll), "-o", str(tmp / f"dask{workers}"),
                                     "--workers", str(workers), *options])
            rows.append((f"batch --workers {workers} (Dask LocalCluster)", seconds))
        print("\n| run | seconds | ratio to the faster sequential batch |\n|---|---|---|")
        for name, seconds in rows:
            print(f"| {name} | {seconds:.1f} | {seconds / base:.2f}× |")
        print("\nthe last batch's report:\n" + report)


if __name__ == "__main__":
    main()
