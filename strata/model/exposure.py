"""Per-photo exposure and white balance, estimated from texels that several photos see (before any fit).

Photos of one object rarely share one exposure: auto-exposure, a flash that recharges, a white balance that
drifts. Warped into the atlas, each chart then takes the brightness of the views that happen to see it,
and neighbouring charts differ (a patchwork). In linear light a photo's exposure and white balance are one
gain per channel, so view i sees texel t as c_it = g_i · a_t (a_t the texel's radiance toward the views,
taken as the same for all of them).

**Estimate.** Per channel, in logs: l_it = G_i + A_t + ε_it, G = log g, A = log a, over the texels t that at
least two views see (a texel one view sees says nothing about gains), with the warp's weights w_it (cos θ)
times robust weights. Eliminating A_t = Σ_i w_it (l_it − G_i) / W_t (W_t = Σ_i w_it) leaves m equations,

    Σ_j (δ_ij W_i − Σ_t w_it w_jt / W_t) G_j = Σ_t w_it l_it − Σ_t (w_it / W_t) Σ_j w_jt l_jt,

a weighted graph Laplacian of the views (two views linked by the texels both see), singular along G = const:
the gains are relative, so Σ_i G_i = 0 is added (the geometric mean gain is 1, the model keeps the views'
average exposure). Views in a part of the graph no texel links to the rest keep that part's own mean 0.

**Robustness.** The hull is not the surface, so a texel is not quite the same point in every view, highlights
move, and the silhouette's edge can bring dark background in: those residuals are not exposure. Each of
:data:`ROUNDS` rounds reweights the residuals r_it = l_it − G_i − A_t by Cauchy weights 1 / (1 + (r/σ)²),
σ = 2.5 · 1.4826 · median |r| (their robust spread), and observations darker than :data:`DARK` (linear) are
left out (their logs are dominated by noise). A random sample of at most :data:`SAMPLES` linked texels
keeps the m × m solve cheap; the gains are clipped to [1/4, 4].

The photos are divided by their gains before fitting, so the fit sees one exposure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strata.model.view_textures import ViewTextures

SAMPLES = 100_000
ROUNDS = 4
DARK = 2e-3
CAUCHY = 2.5
MAX_GAIN = 4.0


@dataclass(frozen=True, eq=False)
class Exposure:
    """``gains`` (m, 3) per view and linear RGB channel (geometric mean 1 per channel); ``texels`` how many
    linked texels the estimate used; ``spread`` the robust spread (log units) of the residuals after it."""

    gains: np.ndarray
    texels: int
    spread: float

    def summary(self) -> str:
        luma = self.gains @ np.array([0.2126, 0.7152, 0.0722])
        return (f"exposure: gains {luma.min():.3f}–{luma.max():.3f} (luma) from {self.texels} texels seen "
                f"twice or more, residual spread {self.spread:.3f}")


def _solve(logs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """G (m,) minimizing Σ w (l − G_i − A_t)² with Σ G = 0, for logs and weights (m, n)."""
    total = w.sum(axis=0)
    share = w / np.maximum(total, 1e-30)
    laplacian = np.diag(w.sum(axis=1)) - share @ w.T
    rhs = (w * logs).sum(axis=1) - share @ (w * logs).sum(axis=0)
    m = len(logs)
    gauge = np.ones((m, m)) / m
    return np.linalg.lstsq(laplacian + gauge, rhs, rcond=None)[0]


def estimate_exposure(views: ViewTextures, samples: int = SAMPLES, seed: int = 0) -> Exposure:
    """Per-view, per-channel gains of the warped ``views`` (see the module text)."""
    m = len(views)
    flat_w = views.weights.reshape(m, -1)
    flat_c = views.textures.reshape(m, -1, 3)
    usable = (flat_w > 0) & (flat_c > DARK).all(axis=2)
    linked = np.flatnonzero(usable.sum(axis=0) >= 2)
    if m < 2 or len(linked) == 0:
        return Exposure(np.ones((m, 3), np.float32), 0, 0.0)
    if len(linked) > samples:
        linked = np.sort(np.random.default_rng(seed).choice(linked, samples, replace=False))
    w0 = np.where(usable[:, linked], flat_w[:, linked], 0).astype(np.float64)
    logs = np.log(np.maximum(flat_c[:, linked].astype(np.float64), DARK))  # (m, n, 3)
    gains = np.zeros((m, 3))
    spread = 0.0
    for c in range(3):
        robust = np.ones_like(w0)
        for _ in range(ROUNDS):
            w = w0 * robust
            g = _solve(logs[..., c], w)
            a = (w * (logs[..., c] - g[:, None])).sum(axis=0) / np.maximum(w.sum(axis=0), 1e-30)
            r = logs[..., c] - g[:, None] - a[None]
            sigma = CAUCHY * 1.4826 * max(float(np.median(np.abs(r[w0 > 0]))), 1e-6)
            robust = 1.0 / (1.0 + (r / sigma) ** 2)
        gains[:, c] = g
        spread = max(spread, sigma / CAUCHY)
    return Exposure(np.clip(np.exp(gains), 1 / MAX_GAIN, MAX_GAIN).astype(np.float32), len(linked), spread)


def corrected(views: ViewTextures, exposure: Exposure) -> ViewTextures:
    """The views with each photo divided by its gains (weights and everything else unchanged)."""
    textures = views.textures / exposure.gains[:, None, None, :]
    return ViewTextures(textures.astype(np.float32), views.weights, views.directions, views.names, views.fill_from)
