"""Per-photo exposure and white balance, estimated from texels that several photos see (before any fit).

Photos of one object rarely share one exposure: auto-exposure, a flash that recharges, a white balance that
drifts. Warped into the atlas, each chart then takes the brightness of the views that happen to see it,
and neighbouring charts differ (a patchwork). In linear light a photo's exposure and white balance are one
gain per channel, so view i sees texel t as c_it = g_i · a_t (a_t the texel's radiance toward the views,
taken as the same for all of them).

**Estimate.** In logs, l_it = G_i + A_t + ε_it (G = log g, A = log a), so two views that see the same texels
differ by d_ij = G_i − G_j on each of them. Each view is paired with its :data:`NEIGHBOURS` nearest views by
direction, and d_ij is the median of l_it − l_jt over the texels both see (at least :data:`MIN_SHARED` of
them, from a random sample of at most :data:`SAMPLES` texels seen twice or more; observations darker than
:data:`DARK` in linear light are left out, their logs are noise). The gains solve the pairs in least squares
weighted by √(shared texels), with Σ_i G_i = 0 (the gains are relative: the geometric mean is 1, the model
keeps the views' average exposure), per channel; they are clipped to [1/4, 4].

**Why neighbours and medians.** The hull is not the surface: a texel shows different points of the object in
two views, more so the wider apart they are, and highlights move. A first version eliminated A_t over all the
views that see a texel (a weighted Laplacian of the views with Cauchy reweighting): on lego, rendered at one
exposure, it found gains of 0.84–1.17 and cost the dynamic texture 0.14 dB on held-out views. Nearby views
see nearly the same points, and a median ignores the texels where they still disagree: on lego the gains
come out 0.93–1.04.

The photos are divided by their gains before fitting, so the fit sees one exposure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strata.model.view_store import ViewStore
from strata.model.view_textures import ViewTextures

SAMPLES = 100_000
NEIGHBOURS = 4
MIN_SHARED = 200
DARK = 2e-3
MAX_GAIN = 4.0


@dataclass(frozen=True, eq=False)
class Exposure:
    """``gains`` (m, 3) per view and linear RGB channel (geometric mean 1 per channel); ``pairs`` how many view
    pairs the estimate used; ``spread`` the median absolute misfit (log units) of the pairs' differences."""

    gains: np.ndarray
    pairs: int
    spread: float

    def summary(self) -> str:
        luma = self.gains @ np.array([0.2126, 0.7152, 0.0722])
        return (f"exposure: gains {luma.min():.3f}–{luma.max():.3f} (luma) from {self.pairs} pairs of neighbouring "
                f"views, misfit {self.spread:.3f}")


def estimate_exposure(views: ViewTextures | ViewStore, samples: int = SAMPLES, seed: int = 0) -> Exposure:
    """Per-view, per-channel gains of the warped ``views`` (see the module text); they are read one view at a
    time (``views.observed(i)``: where view i sees and its colours over one set of texels), twice each."""
    m = len(views)

    def usable(i: int) -> tuple[np.ndarray, np.ndarray]:
        seen, colours = views.observed(i)
        return seen & (colours > DARK).all(axis=1), colours

    counts = sum(usable(i)[0].astype(np.int32) for i in range(m))
    linked = np.flatnonzero(counts >= 2)
    if m < 2 or len(linked) == 0:
        return Exposure(np.ones((m, 3), np.float32), 0, 0.0)
    if len(linked) > samples:
        linked = np.sort(np.random.default_rng(seed).choice(linked, samples, replace=False))
    seen = np.empty((m, len(linked)), bool)
    logs = np.empty((m, len(linked), 3), np.float32)
    for i in range(m):
        u, colours = usable(i)
        seen[i], logs[i] = u[linked], np.log(np.maximum(colours[linked], DARK))
    angle = np.arccos(np.clip(views.directions @ views.directions.T, -1, 1))
    np.fill_diagonal(angle, np.inf)
    nearest = np.argsort(angle, axis=1)[:, :NEIGHBOURS]
    rows, differences, weights = [], [], []
    pairs = sorted({(min(a, int(b)), max(a, int(b))) for a in range(m) for b in nearest[a]})
    for i, j in pairs:
        both = seen[i] & seen[j]
        count = int(both.sum())
        if count >= MIN_SHARED:
            rows.append((i, j))
            differences.append(np.median(logs[i, both] - logs[j, both], axis=0))
            weights.append(np.sqrt(count))
    if not rows:
        return Exposure(np.ones((m, 3), np.float32), 0, 0.0)
    w = np.array(weights)
    system = np.zeros((len(rows) + 1, m))
    for r, (i, j) in enumerate(rows):
        system[r, i], system[r, j] = w[r], -w[r]
    system[-1] = 1.0  # the gauge: Σ G = 0
    rhs = np.vstack([np.array(differences) * w[:, None], np.zeros((1, 3))])
    logs_g = np.linalg.lstsq(system, rhs, rcond=None)[0]
    misfit = (system[:-1] @ logs_g - rhs[:-1]) / w[:, None]
    return Exposure(np.clip(np.exp(logs_g), 1 / MAX_GAIN, MAX_GAIN).astype(np.float32), len(rows),
                    float(np.median(np.abs(misfit))))


def corrected(views: ViewTextures | ViewStore, exposure: Exposure) -> ViewTextures | ViewStore:
    """The views with each photo divided by its gains (weights and everything else unchanged)."""
    return views.divided(exposure.gains)
