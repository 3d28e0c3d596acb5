"""Peak memory of the texture stages: every warped view held at once (the baseline) against the views streamed
through a scratch store within a memory bound (``strata capture``'s default), in the same run.

Each run is a fresh process (so each has its own high-water mark) that makes the whole capture model
(:func:`strata.model.capture_model.build_capture_model`) and reports the peak resident memory of every stage
(:class:`strata.core.profile.StageLog`). The capture is a synthetic turntable made here (``--views`` views of
``--size`` pixels, a ``--texture`` atlas), and with ``--lego`` also NeRF-synthetic lego at the capture's
defaults (about 3 min a run). Runs: ``all at once`` (``memory=None``:
:func:`~strata.model.texture_warp.warp_views`), ``streamed`` (``--memory``, default 2 GiB) and ``streamed,
tight`` (just above what the stages need for one view, with a third of the fit's stacks: they go to scratch
files, read in a few passes). The streamed model must be the baseline's to the bit (planes and coefficients),
the tight one to rounding (its basis is made a block at a time); the table says which.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/texture_memory.py [--views 64 --size 640x480] [--lego]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
OUT = Path(__file__).resolve().parent / "out" / "texture_memory"
TEXTURE_STAGES = ("warp", "exposure", "texture")


def child(args: argparse.Namespace) -> None:
    """One run in this process: the model's planes to ``--planes`` (npz), the stage table to stdout (JSON)."""
    from strata.capture.formats import load_capture
    from strata.model.capture_model import CaptureConfig, build_capture_model

    capture = load_capture(args.capture)
    config = CaptureConfig(**json.loads(args.config))
    result = build_capture_model(lambda i: capture.image(i)[..., :3], capture.all_masks(), capture.cameras, config,
                                 source=str(args.capture))
    channels = result.model.texture.channels
    np.savez(args.planes, *[a for ch in channels for a in (ch.mean, ch.basis, ch.coefficients)])
    print(json.dumps({"stages": result.log.stages, "size": list(result.atlas.size),
                      "basis": list(result.model.basis_counts)}))


def run(capture: Path, config: dict, planes: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", "--capture", str(capture), "--config",
                          json.dumps(config), "--planes", str(planes)], capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"the run with {config} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def tight_memory(capture: Path, size: list[int], basis: list[int]) -> float:
    """A bound just above what the texture stages need for one view, with a third of the stacks: the stacks go
    to scratch files, read in about three passes."""
    from strata.capture.formats import load_capture
    from strata.model.dynamic_texture import DynamicTextureConfig, fit_bytes, fit_plan
    from strata.model.texture_memory import texture_plan

    cameras, config = load_capture(capture).cameras, DynamicTextureConfig(basis=tuple(basis))
    plan = texture_plan(1 << 40, cameras, tuple(size), config)
    stacks = fit_plan(len(cameras), tuple(size), config).stack_bytes
    return max(plan.warp_bytes, fit_bytes(tuple(size), config) + stacks / 3)


def compare(capture: Path, name: str, config: dict, runs: dict[str, float | None], tight: bool = False) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        stages, planes = {}, {}
        for label, memory in runs.items():
            path = Path(tmp) / f"{len(planes)}.npz"
            out = run(capture, {**config, "memory": memory}, path)
            stages[label] = out["stages"]
            with np.load(path) as z:
                planes[label] = [z[k] for k in z.files]
        if tight:
            path = Path(tmp) / "tight.npz"
            memory = tight_memory(capture, out["size"], out["basis"])
            stages["streamed, tight"] = run(capture, {**config, "memory": memory}, path)["stages"]
            with np.load(path) as z:
                planes["streamed, tight"] = [z[k] for k in z.files]
    labels = list(stages)
    base = labels[0]
    print(f"\n{name}: peak resident MB per stage (each run a fresh process)")
    print(f"  {'stage':10s}" + "".join(f"{label:>18s}" for label in labels))
    for stage in stages[base]:
        print(f"  {stage:10s}" + "".join(f"{stages[label][stage]['peak_mb']:18.0f}" for label in labels))
    peaks = {label: max(stages[label][s]["peak_mb"] for s in TEXTURE_STAGES) for label in labels}
    print(f"  {'texture stages':14s}" + "".join(f"{peaks[label]:14.0f}" for label in labels) + "   (largest of "
          + ", ".join(TEXTURE_STAGES) + ")")
    print(f"  {'ratio':14s}" + "".join(f"{peaks[label] / peaks[base]:14.2f}" for label in labels))
    for label in labels[1:]:
        same = all(np.array_equal(a, b) for a, b in zip(planes[base], planes[label], strict=True))
        worst = max(float(np.abs(a - b).max()) if a.size else 0.0 for a, b in
                    zip(planes[base], planes[label], strict=True))
        split = stages[label]["texture"].get("split", "")
        print(f"  {label}: {'the same model to the bit' if same else f'models differ by up to {worst:.2e}'}; {split}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=64)
    parser.add_argument("--size", default="640x480", help="synthetic photo size WxH")
    parser.add_argument("--texture", type=int, default=1024, help="largest atlas side of the synthetic capture")
    parser.add_argument("--memory", type=float, default=2 << 30, help="bytes of the streamed run (default 2 GiB)")
    parser.add_argument("--lego", action="store_true", help="also lego at the defaults, when present")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--capture", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--config", help=argparse.SUPPRESS)
    parser.add_argument("--planes", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args)
        return
    from strata.synthetic.turntable import write_synthetic_capture

    w, h = (int(v) for v in args.size.lower().split("x"))
    folder = OUT / f"turntable_{args.views}_{w}x{h}"
    if not (folder / "cameras.json").exists():
        OUT.mkdir(parents=True, exist_ok=True)
        write_synthetic_capture(folder, views=args.views, size=(w, h), gloss=0.6)
    compare(folder, f"synthetic turntable, {args.views} views of {w}×{h}, --texture {args.texture}",
            {"resolution": 128, "faces": 5000, "texture": args.texture},
            {"all at once": None, "streamed": args.memory}, tight=True)
    lego = DATA / "nerf_synthetic_lego_train"
    if args.lego and lego.exists():
        compare(lego, "lego, 100 views of 800×800, the capture's defaults", {},
                {"all at once": None, "streamed": args.memory})


if __name__ == "__main__":
    main()
