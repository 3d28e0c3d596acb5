"""Structure error of a reconstruction against known points: RMS after the best similarity, over the size."""

from __future__ import annotations

import numpy as np

from strata.capture.factorization import SfmResult, align_similarity


def structure_error(result: SfmResult, truth: np.ndarray, keep: np.ndarray | None = None) -> float:
    """RMS point error after the best similarity transform (reflection allowed: under orthography the
    depth-reversed shape fits the images as well), divided by the true points' RMS radius."""
    keep = np.ones(len(truth), dtype=bool) if keep is None else keep
    a, b = result.points[keep], truth[keep]
    s, r, t = align_similarity(a, b, allow_reflection=True)
    err = np.sqrt((((s * a @ r.T + t) - b) ** 2).sum(1).mean())
    return float(err / np.sqrt(((b - b.mean(0)) ** 2).sum(1).mean()))
