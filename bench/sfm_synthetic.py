"""Factorization on synthetic tracks with known truth: structure error against the noise level.

For each noise level σ (px), the table gives the structure error: the RMS after the best similarity, over the
80 px RMS radius of the points (:mod:`strata.eval.structure`), in per cent. It is the mean over ``--seeds``
seeds of 30 cameras × 100 points (:mod:`strata.synthetic.tracks`), with the defaults (``--camera-model auto``,
robust) unless a column says otherwise. Columns: clean orthographic tracks; a ±30 % zoom (weak perspective),
with the automatic model and forced orthographic; 5 % of the entries thrown 20–50 px off on their own (issue
17); 5 % gross outlier points with the robust fit (error over the inliers) and the plain fit; 20 % missing
entries; both. σ/80 is printed for scale: an unbiased estimator's error grows in proportion to it.
"""

from __future__ import annotations

import argparse

import numpy as np

from strata.capture.factorization import factorize
from strata.eval.structure import structure_error
from strata.synthetic.tracks import synthetic_tracks

CASES = (("clean", {}, {}), ("±30% zoom", {"scales": (0.7, 1.3)}, {}),
         ("±30% zoom, ortho", {"scales": (0.7, 1.3)}, {"model": "orthographic"}),
         ("5% entries", {"entry_outliers": 0.05}, {}), ("5% outl. robust", {"outliers": 0.05}, {}),
         ("5% outl. plain", {"outliers": 0.05}, {"robust": False}), ("20% missing", {"missing": 0.2}, {}),
         ("20% miss + 5% outl", {"missing": 0.2, "outliers": 0.05}, {}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--noise", type=lambda t: [float(v) for v in t.split(",")], default=[0.25, 0.5, 1.0, 2.0])
    args = parser.parse_args()
    print(f"{'σ px':>6s} {'σ/80 %':>8s} " + " ".join(f"{name:>18s}" for name, _, _ in CASES))
    for noise in args.noise:
        cells = []
        for _, options, fit in CASES:
            errors = []
            for seed in range(args.seeds):
                made = synthetic_tracks(seed, noise=noise, **options)
                result = factorize(made.tracks, **fit)
                errors.append(structure_error(result, made.points, ~made.outliers))
            cells.append(f"{100 * np.mean(errors):18.3f}")
        print(f"{noise:6.2f} {100 * noise / 80:8.3f} " + " ".join(cells))


if __name__ == "__main__":
    main()
