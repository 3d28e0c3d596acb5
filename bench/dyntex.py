"""Benchmark: building a dynamic texture (streamed Gram-matrix PCA) vs numpy's full SVD of the same stack.

Input: m synthetic linear-RGB images of S×S texels, generated on the fly by a callable (never all stored as
RGB): a smooth pattern of rank 8 per colour channel (sums of separable cosine products with per-image
coefficients) plus Gaussian noise (σ = 0.01), so the stack has a few strong directions and a noise floor.

* ``fit``: :func:`strata.model.dynamic_texture.fit_dynamic_texture` with the default configuration (16 Y, 4 U,
  4 V basis images; U and V at half resolution), end to end: generating and loading each image once, the
  RGB → YUV conversion and chroma box filter, centring, the Gram matrices, their eigen-decomposition, the
  basis images and the coefficients of all three channels.
* ``svd``: the same YUV stacks (Y at S×S, U and V at S/2×S/2; the same generator and conversion, timed
  apart as ``load``), each centred and decomposed by ``np.linalg.svd(X, full_matrices=False)`` — all three
  channels, so both sides produce the same thing (the SVD gives every component, the fit the top k).
* ``gen``: the generator alone over all m images, to show how much of both is spent making the input.

Each runs in a fresh ``python bench/dyntex.py --worker SPEC`` subprocess (the driver imports no numpy, as a
child's ru_maxrss starts at its parent's high-water mark). A worker resets the kernel's RSS high-water mark
(``/proc/self/clear_refs``) where allowed, reads its RSS, runs, and reports peak memory = ru_maxrss after −
RSS before. The fit's eigenvalues are checked against the SVD's squared singular values.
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

from workers import REPO, peak_rss_mb, rss_mb, spawn

from strata.core.profile import reset_peak_rss

RESULT_MARK = "DYNTEX_BENCH_RESULT "
RANK, NOISE = 8, 0.01


def _generator(size: int, seed: int):
    """load(i) → size×size×3 float32 linear RGB: base + Σ_r c_ir u_r v_rᵀ per colour channel + noise."""
    import numpy as np

    rng = np.random.default_rng(seed)
    x = (np.arange(size) + 0.5) / size
    freq = rng.uniform(0.5, 6.0, size=(2, RANK, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(2, RANK, 3))
    u = np.cos(2 * np.pi * freq[0][None] * x[:, None, None] + phase[0][None]).astype(np.float32)  # size×R×3
    v = np.cos(2 * np.pi * freq[1][None] * x[:, None, None] + phase[1][None]).astype(np.float32)
    weight = (0.15 / np.arange(1, RANK + 1)).astype(np.float32)

    def load(i: int):
        r = np.random.default_rng([seed, i])
        coeff = r.normal(size=(RANK, 3)).astype(np.float32) * weight[:, None]
        img = np.empty((size, size, 3), dtype=np.float32)
        for ch in range(3):
            img[..., ch] = 0.4 + (u[:, :, ch] * coeff[:, ch]) @ v[:, :, ch].T
        img += NOISE * r.standard_normal((size, size, 3), dtype=np.float32)
        return img

    return load


def _run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    import gc

    import numpy as np

    from strata.core.colour import rgb_to_yuv
    from strata.model.dynamic_texture import DynamicTextureConfig, downsample_box, fit_dynamic_texture

    m, size = spec["images"], spec["size"]
    load = _generator(size, spec["seed"])
    config = DynamicTextureConfig()
    gc.collect()
    reset = reset_peak_rss()
    rss_before = rss_mb()
    out: dict[str, Any] = {"kind": spec["kind"], "peak_reset": reset}
    t0 = time.perf_counter()
    if spec["kind"] == "gen":
        for i in range(m):
            load(i)
    elif spec["kind"] == "fit":
        dt = fit_dynamic_texture(load, m, config)
        out["eigenvalues"] = [ch.eigenvalues.tolist() for ch in dt.channels]
        out["nbytes_int8"] = dt.nbytes("int8")
    else:
        shapes = [(-(-size // f)) ** 2 for f in config.factor]
        stacks = [np.empty((m, n), dtype=np.float32) for n in shapes]
        for i in range(m):
            yuv = rgb_to_yuv(load(i))
            for c, f in enumerate(config.factor):
                stacks[c][i] = downsample_box(yuv[..., c], None, f)[0].ravel()
        out["load_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        sv = []
        for c in range(3):
            x = stacks[c]
            x -= x.mean(axis=0)
            _, s, _ = np.linalg.svd(x, full_matrices=False)
            sv.append((s[: config.basis[c]].astype(np.float64) ** 2).tolist())
            stacks[c] = None
            del x
        out["svd_s"] = time.perf_counter() - t1
        out["eigenvalues"] = sv
    out["wall_s"] = time.perf_counter() - t0
    out["peak_delta_mb"] = peak_rss_mb() - rss_before
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Dynamic-texture build (streamed Gram PCA) vs numpy full SVD of the "
                                "same Y/U/V stacks: seconds, their ratio, and peak memory, each in a fresh process.")
    p.add_argument("--images", type=int, default=100, help="number of images m (default: %(default)s)")
    p.add_argument("--size", type=int, default=1024, help="texture side S in texels (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default: %(default)s)")
    p.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "dyntex.json", metavar="OUT.json",
                   help="write every number here (default: %(default)s)")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker is not None:
        print(RESULT_MARK + json.dumps(_run_worker(json.loads(args.worker))), flush=True)
        return

    print(f"Dynamic texture build vs numpy SVD: {args.images} images × {args.size}² × 3 channels "
          f"(synthetic rank {RANK} + noise σ={NOISE}, generated on the fly)")
    print(f"python {platform.python_version()}, {os.cpu_count()} CPUs; load average at start "
          "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    runs = {}
    for kind in ("gen", "fit", "svd"):
        sys.stderr.write(f"  running {kind} ... ")
        sys.stderr.flush()
        spec = {"kind": kind, "images": args.images, "size": args.size, "seed": args.seed}
        runs[kind] = spawn(__file__, spec, RESULT_MARK, kind)
        sys.stderr.write(f"{runs[kind]['wall_s']:.1f} s\n")
    gen, fit, svd = runs["gen"], runs["fit"], runs["svd"]
    fit_compute = fit["wall_s"] - gen["wall_s"]
    print(f"  generate only           {gen['wall_s']:8.2f} s   peak Δ {gen['peak_delta_mb']:8.1f} MB")
    print(f"  fit (Y16 U4 V4, UV ½)   {fit['wall_s']:8.2f} s   peak Δ {fit['peak_delta_mb']:8.1f} MB   "
          f"(≈ {fit_compute:.2f} s beyond generating)")
    print(f"  svd, 3 channels         {svd['wall_s']:8.2f} s   peak Δ {svd['peak_delta_mb']:8.1f} MB   "
          f"(load {svd['load_s']:.2f} s + svd {svd['svd_s']:.2f} s)")
    print(f"  svd/fit: end to end {svd['wall_s'] / fit['wall_s']:.2f}×, compute only "
          f"{svd['svd_s'] / max(fit_compute, 1e-9):.2f}× (svd alone vs fit minus generation); "
          f"peak memory {svd['peak_delta_mb'] / fit['peak_delta_mb']:.2f}×")
    worst = max(abs(a / b - 1.0) for fe, se in zip(fit["eigenvalues"], svd["eigenvalues"], strict=True)
                for a, b in zip(fe, se, strict=False))
    print(f"  fit eigenvalues vs svd σ²: max relative difference {worst:.2e}; "
          f"model size (int8 basis) {fit['nbytes_int8'] / 2**20:.1f} MiB")
    if not all(r["peak_reset"] for r in runs.values()):
        print("note: the RSS high-water mark could not be reset; peak Δ values are upper bounds")
    print("load average at end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"images": args.images, "size": args.size, "runs": runs}, indent=2))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
