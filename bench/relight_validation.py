"""Benchmark: coefficient functions chosen by validation and the automatic basis (issue 13), against PTM and HSH.

Every method is fitted on training lights and renders held-out lights; PSNR and SSIM of the sRGB 8-bit renders
over the mask, bytes per pixel of the stored 8-bit planes (plus the dynamic texture's float16 LUT), as
:mod:`strata.eval.relight` counts them. Data sets:

(a) UW photometric stereo (``--uw``: buddha and gray, 12 lights): leave-one-out, inside the object mask.
(b) The synthetic relief (:mod:`strata.synthetic.light_stage`, 256×192): ``64+16`` = 64 training and 16
    held-out lights (``bench/light_stage.py``'s set) and ``48+16`` (64 lights in all, 16 held out), cropped
    to the relief, over its mask.
(c) SynthRTI Single/Object1 (``--synthrti``, 8 materials): fitted on ``materialK/Dome`` (49 lights), scored
    on ``materialK/Test`` (20 lights), the whole 320×320 image. ``dirs.lp`` is read by a small local parser
    (first line the count, then ``name x y z``, x right, y up, z toward the camera: Strata's surface frame).

Methods: the dynamic texture at 6/2/2 (the old default basis) with each coefficient-function candidate of
:mod:`strata.model.coefficient_fit` (``rbf`` is the old default), and with the validated choice (``auto``);
``DT auto ≤9`` (``--basis auto``: counts and coefficients chosen on the training lights, ≤ 9 B/px), and the
same basis with the old RBF; RGB and LRGB PTM; HSH of order 2 and 3. For the automatic fits the most common
choice over the folds is printed.

(d) A plot (``bench/out/relight_validation.png``): held-out PSNR on SynthRTI's Test lights against the number of
training lights (6, 12, 24, 49 of Dome, spread over it) for DT auto, PTM (LRGB) and HSH.

(e) Time (``--timing``): the relightable fit on ``bench/dyntex.py``'s synthetic stack (100 images × 1024² by
default, the default 16/4/4 basis): the old fit (``fit_dynamic_texture`` + the cubic RBF LUT, i.e. today's
``bench/dyntex.py`` fit plus the LUT) against the new one with validated coefficients and with ``--basis auto``,
alternating, best of ``--repeats``, in this one process; and ``fit_dynamic_texture`` alone (what
``bench/dyntex.py`` times, unchanged).

Writes ``bench/out/relight_validation.json`` and the plot.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from strata.capture.formats import load_capture  # noqa: E402
from strata.core.colour import linear_to_srgb8, srgb_to_linear  # noqa: E402
from strata.core.images import read_image  # noqa: E402
from strata.eval.relight import (  # noqa: E402
    Method,
    auto_dynamic_texture_method,
    baseline_methods,
    dynamic_texture_method,
    masked_ssim,
    psnr,
    to_surface_frame,
)
from strata.model.coefficient_fit import CANDIDATE_NAMES  # noqa: E402
from strata.synthetic.light_stage import INFO_FILE, write_light_stage_capture  # noqa: E402

DATA = REPO.parent / "shared" / "data"
BASIS = (6, 2, 2)


def read_lp(path: Path) -> tuple[list[str], np.ndarray]:
    """An RTI ``.lp`` file: image names and unit light directions (x right, y up, z toward the camera)."""
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    n = int(lines[0][0])
    rows = lines[1:n + 1]
    if len(rows) != n:
        raise SystemExit(f"{path}: {len(rows)} lights, the first line says {n}")
    dirs = np.array([[float(v) for v in r[1:4]] for r in rows])
    return [r[0] for r in rows], dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def linear(photos: np.ndarray) -> np.ndarray:
    return srgb_to_linear(photos / 255.0).astype(np.float32)


def score(photos: np.ndarray, lights: np.ndarray, mask: np.ndarray, splits, method: Method, ssim: bool = True
          ) -> dict:
    """Fit ``method`` on each split's training images (surface-frame ``lights``) and score its held-out ones."""
    p, s, b, t = [], [], [], 0.0
    for train, test in splits:
        start = time.perf_counter()
        render, nbytes = method.fit(linear(photos[train]), lights[train])
        t += time.perf_counter() - start
        for j in test:
            image = linear_to_srgb8(render(lights[j]))
            p.append(psnr(image, photos[j], mask))
            if ssim:
                s.append(masked_ssim(image, photos[j], mask))
            b.append(nbytes)
    return {"method": method.name, "psnr": float(np.mean(p)), "ssim": float(np.mean(s)) if s else None,
            "bytes_per_pixel": float(np.mean(b)) / mask.size, "fit_s": t / len(splits), "held_out": len(p)}


def methods(reports: dict[str, list]) -> list[Method]:
    out = [dynamic_texture_method(BASIS, c) for c in CANDIDATE_NAMES]
    out.append(dynamic_texture_method(BASIS))
    reports["DT auto ≤9"], reports["DT auto ≤9 rbf"] = [], []
    out.append(auto_dynamic_texture_method(9.0, reports=reports["DT auto ≤9"]))
    out.append(auto_dynamic_texture_method(9.0, "rbf", reports=reports["DT auto ≤9 rbf"]))
    return out + baseline_methods()


def choice(reports: list) -> str:
    if not reports:
        return ""
    basis = Counter("/".join(map(str, r.basis)) for r in reports).most_common(1)[0]
    coef = Counter(r.coefficients for r in reports).most_common(1)[0]
    held = [r.loo_psnr.get(r.coefficients) for r in reports if r.validated]
    return (f"{basis[0]} ({basis[1]}/{len(reports)}), {coef[0]} ({coef[1]}/{len(reports)})"
            + (f", held-out {np.mean(held):.1f} dB (linear)" if held else ""))


def table(name: str, rows: list[dict]) -> None:
    print(f"\n{name}")
    print(f"  {'method':<20} {'PSNR dB':>8} {'SSIM':>7} {'B/px':>6} {'fit s':>6}   choice")
    for r in rows:
        print(f"  {r['method']:<20} {r['psnr']:8.2f} {r['ssim'] if r['ssim'] is not None else float('nan'):7.4f} "
              f"{r['bytes_per_pixel']:6.2f} {r['fit_s']:6.2f}   {r.get('choice', '')}")


def run_set(name: str, photos, lights, mask, splits, results: dict, ssim: bool = True) -> list[dict]:
    reports: dict[str, list] = {}
    rows = []
    for m in methods(reports):
        r = score(photos, lights, mask, splits, m, ssim)
        r["choice"] = choice(reports.get(m.name, []))
        rows.append(r)
        sys.stderr.write(f"  {name}: {m.name} {r['psnr']:.2f} dB\n")
    table(name, rows)
    results[name] = rows
    return rows


def uw(results: dict, root: Path) -> None:
    for obj in ("buddha", "gray"):
        capture = load_capture(root / obj)
        photos = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
        lights = to_surface_frame(np.array([light.direction for light in capture.lights]))
        splits = [(np.setdiff1d(np.arange(len(photos)), [j]), np.array([j])) for j in range(len(photos))]
        run_set(f"UW {obj} (leave-one-out of {len(photos)}, mask)", photos, lights, capture.mask(0), splits, results)


def relief(results: dict) -> None:
    for train_n, test_n in ((64, 16), (48, 16)):
        with tempfile.TemporaryDirectory() as tmp:
            folder = write_light_stage_capture(Path(tmp) / "stage", train_n, test_n, (256, 192))
            capture = load_capture(folder)
            info = json.loads((folder / INFO_FILE).read_text())
            photos = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
            mask = capture.mask(0)
        names = [p.name for p in capture.images]
        train = np.array([names.index(n) for n in info["train"]])
        test = np.array([names.index(n) for n in info["test"]])
        lights = to_surface_frame(np.stack([light.direction for light in capture.lights]))
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
        run_set(f"relief {train_n}+{test_n} (256×192, relief mask)", photos[:, box[0], box[1]], lights, mask[box],
                [(train, test)], results)


def synthrti_material(root: Path, k: int):
    parts = {}
    for part in ("Dome", "Test"):
        names, dirs = read_lp(root / f"material{k}" / part / "dirs.lp")
        parts[part] = (np.stack([read_image(root / f"material{k}" / part / n)[..., :3] for n in names]), dirs)
    photos = np.concatenate([parts["Dome"][0], parts["Test"][0]])
    lights = np.concatenate([parts["Dome"][1], parts["Test"][1]])
    n = len(parts["Dome"][0])
    return photos, lights, n


def synthrti(results: dict, root: Path, materials: list[int]) -> None:
    for k in materials:
        photos, lights, n = synthrti_material(root, k)
        mask = np.ones(photos.shape[1:3], dtype=bool)  # no black background: the whole image
        run_set(f"SynthRTI material{k} (Dome {n} → Test {len(photos) - n}, whole image)", photos, lights, mask,
                [(np.arange(n), np.arange(n, len(photos)))], results)


def sweep(results: dict, root: Path, materials: list[int], counts: list[int], out: Path) -> None:
    curves = {}
    for k in materials:
        photos, lights, n = synthrti_material(root, k)
        mask = np.ones(photos.shape[1:3], dtype=bool)
        test = np.arange(n, len(photos))
        for count in counts:
            train = np.unique(np.round(np.linspace(0, n - 1, count)).astype(int))
            reports: list = []
            for m in [auto_dynamic_texture_method(9.0, reports=reports), baseline_methods()[1],
                      *baseline_methods()[2:]]:
                if m.name.startswith("HSH") and len(train) < int(m.name[-1]) ** 2:
                    continue
                if m.name.startswith("PTM") and len(train) < 6:
                    continue
                r = score(photos, lights, mask, [(train, test)], m, ssim=False)
                curves.setdefault(f"material{k}", {}).setdefault(m.name, []).append((len(train), r["psnr"],
                                                                                      r["bytes_per_pixel"]))
                sys.stderr.write(f"  sweep material{k} {len(train)} lights: {m.name} {r['psnr']:.2f}\n")
            curves[f"material{k}"].setdefault("DT choice", []).append((len(train), choice(reports)))
    results["sweep"] = curves
    print("\n(d) SynthRTI held-out PSNR against training lights (subsets of Dome, spread over it)")
    for mat, c in curves.items():
        for name, pts in c.items():
            if name != "DT choice":
                print(f"  {mat:<10} {name:<12} " + "  ".join(f"{n}: {p:.2f} ({b:.1f} B/px)" for n, p, b in pts))
        print(f"  {mat:<10} DT auto chose " + "; ".join(f"{n}: {c}" for n, c in c["DT choice"]))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(5.5 * len(curves), 4.2), squeeze=False)
    for ax, (mat, c) in zip(axes[0], curves.items(), strict=True):
        for name, pts in c.items():
            if name == "DT choice":
                continue
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=name)
        ax.set_xscale("log", base=2)
        ax.set_xticks(counts, [str(v) for v in counts])
        ax.set_xlabel("training lights (of Dome's 49)")
        ax.set_ylabel("held-out PSNR on Test (dB)")
        ax.set_title(f"SynthRTI {mat}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(f"  plot: {out}")


def timing(results: dict, images: int, size: int, repeats: int) -> None:
    from dyntex import _generator

    from strata.model.direction_lut import build_lut, fit
    from strata.model.dynamic_texture import DynamicTextureConfig, fit_dynamic_texture
    from strata.model.relightable import fit_relightable_report

    load = _generator(size, 0)
    stack = np.stack([load(i) for i in range(images)])
    rng = np.random.default_rng(1)
    lights = rng.normal(size=(images, 3))
    lights[:, 2] = np.abs(lights[:, 2]) + 0.3
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    config = DynamicTextureConfig()

    def texture_only():
        fit_dynamic_texture(lambda i: stack[i], images, config)

    def old():
        texture = fit_dynamic_texture(lambda i: stack[i], images, config)
        y = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
        build_lut(fit(lights, y), 32, "hemisphere")

    runs = {"fit_dynamic_texture (bench/dyntex.py's fit)": texture_only,
            "old relightable fit (+ RBF LUT)": old,
            "new, validated coefficients": lambda: fit_relightable_report(stack, lights, config),
            "new, --basis auto": lambda: fit_relightable_report(stack, lights, config, basis="auto")}
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(repeats):
        for name, f in runs.items():
            start = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - start)
            sys.stderr.write(f"  timing {name}: {times[name][-1]:.2f} s\n")
    best = {k: min(v) for k, v in times.items()}
    base = best["old relightable fit (+ RBF LUT)"]
    print(f"\n(e) fit time, {images} images × {size}² (bench/dyntex.py's stack, basis 16/4/4), best of {repeats}")
    for k, v in best.items():
        print(f"  {k:<44} {v:7.2f} s   {v / base:5.2f}× the old fit")
    results["timing"] = {"images": images, "size": size, "repeats": repeats, "seconds": times,
                         "ratio_to_old": {k: v / base for k, v in best.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--uw", type=Path, default=DATA / "uw_cse455_psmImages")
    ap.add_argument("--synthrti", type=Path, default=DATA / "synthrti_single_object1")
    ap.add_argument("--materials", default="1,2,3,4,5,6,7,8")
    ap.add_argument("--sweep-materials", default="1,5")
    ap.add_argument("--sweep-counts", default="6,12,24,49")
    ap.add_argument("--sets", default="uw,relief,synthrti,sweep", help="comma-separated: uw, relief, synthrti, sweep")
    ap.add_argument("--timing", action="store_true", help="also time the fit on bench/dyntex.py's stack")
    ap.add_argument("--timing-images", type=int, default=100)
    ap.add_argument("--timing-size", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "out")
    args = ap.parse_args()
    sets = args.sets.split(",")
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict = {}
    if "uw" in sets and args.uw.is_dir():
        uw(results, args.uw)
    if "relief" in sets:
        relief(results)
    if "synthrti" in sets and args.synthrti.is_dir():
        synthrti(results, args.synthrti, [int(v) for v in args.materials.split(",")])
    if "sweep" in sets and args.synthrti.is_dir():
        sweep(results, args.synthrti, [int(v) for v in args.sweep_materials.split(",")],
              [int(v) for v in args.sweep_counts.split(",")], args.out / "relight_validation.png")
    if args.timing:
        timing(results, args.timing_images, args.timing_size, args.repeats)
    (args.out / "relight_validation.json").write_text(json.dumps(results, indent=1))
    print(f"\nwrote {args.out / 'relight_validation.json'}")


if __name__ == "__main__":
    main()
