"""Coefficient functions over the light direction, chosen by validation; held-out PCA from the Gram matrix.

A relightable dynamic texture (:mod:`strata.model.relightable`) needs, per basis image, its coefficient as a
function f of the light direction d, known only at the m training lights. The cubic RBF through the samples
(:mod:`strata.model.direction_lut`, λ = 0) interpolates noise and the idiosyncrasies of each image, and swings
between sparse samples; a low-order polynomial cannot follow shadows and highlights. So several families are
fitted and the one that best predicts **images it was not fitted to** is kept.

**Candidates.** Every candidate is a penalized fit in one space of functions,

    f(d) = Σ_i w_i φ(‖d − d_i‖) + Σ_t c_t p_t(d),    φ(r) = r³,

minimizing Σ_i (f(d_i) − y_i)² + λ wᵀΦw over w ⊥ P (Pᵀw = 0, the usual side condition), i.e. solving

    [Φ + λI  P] [w]   [y]
    [Pᵀ      0] [c] = [0].

λ = 0 is the interpolant, λ → ∞ the least-squares fit of the terms p_t alone (w → 0). The term sets
(:func:`terms`): ``affine`` (1, x, y, z), ``ptm`` (PTM's biquadratic in (x, y)), ``quadratic`` (PTM's terms
and z), ``cubic`` (all monomials of degree ≤ 3 in (x, y)), ``hsh2`` / ``hsh3`` (hemispherical harmonics of
order 2 and 3, :mod:`strata.model.reflectance_fit`), ``hsh3+xy`` (order 3 and x, y). :data:`CANDIDATES`:
``rbf`` (affine, λ = 0: the old default), ``rbf-loo`` and ``rbf-gcv`` (affine, λ by leave-one-out or by
generalized cross-validation), ``ptm``, ``cubic``, ``hsh2``, ``hsh3`` (λ = ∞), ``hybrid`` and ``hybrid-hsh``
(the quadratic or ``hsh3+xy`` terms plus an RBF of their residual, λ by leave-one-out from 0 to ∞, so each
includes its pure polynomial fit and the interpolant). A kernel part needs the affine functions among the
terms: r³ is conditionally positive definite of order 2, so QᵀΦQ > 0 on the null space Q of Pᵀ. Where λ
is chosen, one λ serves every coefficient of the model (the least leave-one-out error summed over them,
each weighted by its image-space weight): a λ per coefficient fitted the noise of the validation instead.
Every function is clamped to its training values' range widened by half of it on each side, so the table
never extrapolates far beyond anything seen (at the horizon, below the lowest light).

**Leave-one-out in closed form** (Rippa 1999, here with the smoothing term): with Q an orthonormal basis of
null(Pᵀ) and QᵀΦQ = V D Vᵀ, the solution is w = U diag(g) Uᵀ y with U = QV and g = 1/(D + λ), and the
top-left block of the inverse system matrix is U diag(g) Uᵀ. Removing sample i and predicting it leaves the
residual e_i = w_i / (U diag(g) Uᵀ)_ii. For λ = ∞ (terms only) set g = 1: e_i = r_i / (1 − h_ii), the
least-squares identity. One eigen-decomposition per sample set serves every λ; λ is relative to mean(Φ),
as in :func:`strata.model.direction_lut.fit`.

**Held-out PCA from the Gram matrix.** Let A be the m×n stack of one channel (centred on the mean of all m
images) and K = AAᵀ. For a training subset T (t images) and a held-out image h: the subset's centred Gram
is G_T = H K_TT H (H = I − 11ᵀ/t); its eigenpairs (Λ, M) give the subset's basis B = Λ^(−½) Mᵀ H A_T and
training coefficients M Λ^(½); h's projection is p = Λ^(−½) Mᵀ (K_Th − K_TT 1/t), and its squared distance
from the subset's mean is ‖x_h‖² = K_hh − 2 mean_t K_th + mean(K_TT). With the predicted coefficients
ŷ = f(d_h) of k basis images, the held-out error (B orthonormal) is exactly

    ‖x_h − B_k ŷ‖² = (‖x_h‖² − Σ_{i≤k} p_i²) + Σ_{i≤k} (p_i − ŷ_i)²,

the part outside the subset's basis plus the coefficient error. So every fold of every basis count and
candidate is scored in image space (linear YUV) without refitting a texture: only m×m matrices.

**Choosing** (:func:`select`): per held-out sample (image) a score (its PSNR); :data:`REFERENCE`
(``rbf-loo``, which spans the interpolant and the affine fit) is kept unless another candidate's scores,
paired sample by sample, are higher on average by more than :data:`SELECTION_Z` = 2 standard errors. With a
dozen lights the held-out scores are too noisy to pick the best of eight on their means alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strata.core.errors import InputError
from strata.model.direction_lut import check_directions, cubic_kernel
from strata.model.dynamic_texture import top_eigenpairs
from strata.model.reflectance_fit import hsh_basis

TERM_SETS = ("affine", "ptm", "quadratic", "cubic", "hsh2", "hsh3", "hsh3+xy")
# Relative singular-value cut of the term matrix: the affine set keeps direction_lut's 0.01 (rings of samples).
TERM_CUT = {"affine": 0.01}
DEFAULT_TERM_CUT = 1e-6
# λ (relative to mean Φ) tried by leave-one-out; 0 = interpolate, inf = the terms alone.
LAMBDA_GRID = (0.0, *(float(v) for v in np.logspace(-7, 2, 28)))
# Coefficient functions may not leave the training values' range by more than this fraction of it.
CLAMP_MARGIN = 0.5


def terms(name: str, dirs: np.ndarray) -> np.ndarray:
    """The term functions (m, r) of set ``name`` (:data:`TERM_SETS`) at directions (m, 3)."""
    x, y, z = np.asarray(dirs, dtype=np.float64).T
    one = np.ones_like(x)
    if name == "affine":
        cols = [one, x, y, z]
    elif name == "ptm":
        cols = [x * x, y * y, x * y, x, y, one]
    elif name == "quadratic":
        cols = [x * x, y * y, x * y, x, y, one, z]
    elif name == "cubic":
        cols = [x * x, y * y, x * y, x, y, one, x ** 3, x * x * y, x * y * y, y ** 3]
    elif name in ("hsh2", "hsh3"):
        return hsh_basis(np.column_stack([x, y, z]), int(name[3:]))
    elif name == "hsh3+xy":
        return np.column_stack([hsh_basis(np.column_stack([x, y, z]), 3), x, y])
    else:
        raise InputError("coefficient terms", "name", f"expected one of {TERM_SETS}, got {name!r}")
    return np.stack(cols, axis=1)


@dataclass(frozen=True)
class Candidate:
    """A family of coefficient functions: a term set, whether an RBF part is added, the λ values tried."""

    name: str
    terms: str
    smoothing: tuple[float, ...]
    rule: str = "loo"  # how λ is chosen among ``smoothing``: "loo" or "gcv"

    @property
    def kernel(self) -> bool:
        return any(np.isfinite(s) for s in self.smoothing)


CANDIDATES: tuple[Candidate, ...] = (
    Candidate("rbf", "affine", (0.0,)),
    Candidate("rbf-loo", "affine", LAMBDA_GRID),
    Candidate("rbf-gcv", "affine", LAMBDA_GRID, "gcv"),
    Candidate("ptm", "ptm", (np.inf,)),
    Candidate("cubic", "cubic", (np.inf,)),
    Candidate("hsh2", "hsh2", (np.inf,)),
    Candidate("hsh3", "hsh3", (np.inf,)),
    Candidate("hybrid", "quadratic", (*LAMBDA_GRID, np.inf)),
    Candidate("hybrid-hsh", "hsh3+xy", (*LAMBDA_GRID, np.inf)),
)
CANDIDATE_NAMES = tuple(c.name for c in CANDIDATES)
# What "auto" chooses among: all but GCV, which validation on held-out lights prefers more often than test
# lights between the training lights bear out (docs/architecture.md, "Decisions: the micro tier").
AUTO_CANDIDATES = tuple(c for c in CANDIDATE_NAMES if c != "rbf-gcv")
# The candidate kept unless another beats it on held-out samples by SELECTION_Z standard errors.
REFERENCE = "rbf-loo"
SELECTION_Z = 2.0


def candidate(name: str) -> Candidate:
    for c in CANDIDATES:
        if c.name == name:
            return c
    raise InputError("coefficient functions", "name", f"expected one of {CANDIDATE_NAMES}, got {name!r}")


@dataclass(frozen=True, eq=False)
class DirectionFunction:
    """f(d) = Σ_i w_i φ(‖d − d_i‖) + terms(d) c for k channels, clamped per channel to [low, high].

    ``smoothing`` holds each channel's λ (relative to mean Φ; inf = the terms alone)."""

    directions: np.ndarray  # (n, 3)
    weights: np.ndarray  # (n, k)
    terms: str
    coefs: np.ndarray  # (r, k), for every term of the set
    low: np.ndarray  # (k,)
    high: np.ndarray  # (k,)
    smoothing: np.ndarray  # (k,)

    def __call__(self, dirs: np.ndarray) -> np.ndarray:
        d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        value = terms(self.terms, d) @ self.coefs
        if np.any(self.weights):
            value = value + cubic_kernel(d, self.directions) @ self.weights
        return np.clip(value, self.low, self.high)


class _Space:
    """One sample set and term set: everything that every λ and channel shares."""

    def __init__(self, dirs: np.ndarray, term_set: str, kernel: bool):
        self.dirs, self.term_set = dirs, term_set
        full = terms(term_set, dirs)
        _, sv, vt = np.linalg.svd(full, full_matrices=False)
        self.reduce = vt[sv > TERM_CUT.get(term_set, DEFAULT_TERM_CUT) * sv[0]].T  # (r_full, r)
        p = full @ self.reduce
        n, r = p.shape
        q, rr = np.linalg.qr(p, mode="complete")
        null = q[:, r:]
        self.pinv = np.linalg.solve(rr[:r], q[:, :r].T)  # p⁺ (p has full column rank after the cut)
        self.phi = None
        self.scale = 1.0
        if kernel and n > r:
            self.phi = cubic_kernel(dirs, dirs)
            self.scale = float(self.phi.mean())
            d, v = np.linalg.eigh(null.T @ self.phi @ null)
            self.d = np.maximum(d, 1e-12 * max(float(d.max()), 1e-300))
            self.u = null @ v
        else:
            self.d = None
            self.u = null
        self.u2 = self.u ** 2

    def _gains(self, s: float) -> np.ndarray:
        if not np.isfinite(s) or self.d is None:
            return np.ones(self.u.shape[1])
        return 1.0 / (self.d + s * self.scale)

    def loo(self, y: np.ndarray, s: float) -> np.ndarray:
        """Leave-one-out residuals (n, k) at relative λ = s (inf when the sample set cannot tell)."""
        if self.u.shape[1] == 0 or (np.isfinite(s) and self.d is None):
            return np.full(y.shape, np.inf)
        g = self._gains(s)
        num = self.u @ (g[:, None] * (self.u.T @ y))
        den = self.u2 @ g
        ok = den > 1e-10 * max(float(den.max()), 1e-300)
        return np.where(ok[:, None], num / np.where(ok, den, 1.0)[:, None], np.inf)

    def scan(self, y: np.ndarray, smoothing: Sequence[float], weights: np.ndarray, rule: str) -> np.ndarray:
        """Per relative λ of ``smoothing``: the leave-one-out (or GCV) mean squared error summed over the
        channels with ``weights``."""
        out = np.full(len(smoothing), np.inf)
        ok = [i for i, v in enumerate(smoothing) if not (np.isfinite(v) and self.d is None)]
        if self.u.shape[1] == 0 or not ok:
            return out
        g = np.stack([self._gains(smoothing[i]) for i in ok])  # (L, n − r)
        num = self.u @ (g[:, :, None] * (self.u.T @ y)[None])  # (L, n, k)
        if rule == "gcv":
            err = len(y) * np.mean(num ** 2, axis=1) / (g.sum(axis=1) ** 2)[:, None]
        else:
            den = g @ self.u2.T  # (L, n)
            good = den > 1e-10 * np.maximum(den.max(axis=1, keepdims=True), 1e-300)
            e = np.where(good[:, :, None], num / np.where(good, den, 1.0)[:, :, None], np.inf)
            err = np.mean(e ** 2, axis=1)
        out[ok] = err @ weights
        return out

    def gcv(self, y: np.ndarray, s: float) -> np.ndarray:
        """Generalized cross-validation score per channel (k,) at relative λ = s."""
        if self.u.shape[1] == 0 or (np.isfinite(s) and self.d is None):
            return np.full(y.shape[1], np.inf)
        g = self._gains(s)
        num = self.u @ (g[:, None] * (self.u.T @ y))
        return len(y) * np.mean(num ** 2, axis=0) / float(g.sum()) ** 2

    def solve(self, y: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights (n, k) and full term coefficients (r_full, k) with each column's relative λ."""
        w = np.zeros_like(y)
        c = np.zeros((self.pinv.shape[0], y.shape[1]))
        for value in np.unique(s):
            cols = s == value
            yc = y[:, cols]
            if np.isfinite(value) and self.phi is not None:
                g = self._gains(value)
                wc = self.u @ (g[:, None] * (self.u.T @ yc))
                w[:, cols] = wc
                c[:, cols] = self.pinv @ (yc - self.phi @ wc - value * self.scale * wc)
            else:
                c[:, cols] = self.pinv @ yc
        return w, self.reduce @ c


def _clamp_bounds(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = y.min(axis=0), y.max(axis=0)
    margin = CLAMP_MARGIN * (hi - lo)
    return lo - margin, hi + margin


def fit_function(dirs: np.ndarray, values: np.ndarray, cand: Candidate | str, *,
                 column_weights: np.ndarray | None = None, _spaces: dict | None = None
                 ) -> tuple[DirectionFunction, np.ndarray]:
    """Fit candidate ``cand`` to ``values`` (n, k) at unit directions (n, 3).

    Where the candidate tries several λ, one λ serves all k channels: the one with the least leave-one-out
    (or GCV) error summed over the channels, each weighted by ``column_weights`` (its image-space weight;
    default 1). Returns the function and each channel's leave-one-out mean squared error at that λ (inf
    where the candidate has as many terms as samples)."""
    cand = candidate(cand) if isinstance(cand, str) else cand
    d = check_directions(dirs, "sample directions")
    y = np.asarray(values, dtype=np.float64)
    y = y[:, None] if y.ndim == 1 else y
    if len(y) != len(d):
        raise InputError("sample values", "shape", f"expected ({len(d)}, k) values, got {np.shape(values)}")
    key = (cand.terms, cand.kernel)
    space = None if _spaces is None else _spaces.get(key)
    if space is None:
        space = _Space(d, cand.terms, cand.kernel)
        if _spaces is not None:
            _spaces[key] = space
    cw = np.ones(y.shape[1]) if column_weights is None else np.asarray(column_weights, dtype=np.float64)
    if len(cand.smoothing) == 1:
        best = cand.smoothing[0]
    else:
        # one λ for all channels: the least weighted LOO (or GCV) error summed over them
        table = space.scan(y, cand.smoothing, cw, cand.rule)
        table = np.where(np.isfinite(table), table, np.inf)
        best = cand.smoothing[int(np.argmin(table))]
    s = np.full(y.shape[1], best)
    err = np.mean(space.loo(y, best) ** 2, axis=0)
    w, c = space.solve(y, s)
    lo, hi = _clamp_bounds(y)
    return DirectionFunction(d, w, cand.terms, c, lo, hi, s), err


def loo_errors(dirs: np.ndarray, values: np.ndarray, cand: Candidate | str, smoothing: float) -> np.ndarray:
    """Leave-one-out residuals (n, k) of candidate ``cand``'s terms (and kernel) at one relative λ."""
    cand = candidate(cand) if isinstance(cand, str) else cand
    d = check_directions(dirs, "sample directions")
    y = np.asarray(values, dtype=np.float64)
    return _Space(d, cand.terms, cand.kernel or np.isfinite(smoothing)).loo(y[:, None] if y.ndim == 1 else y,
                                                                          smoothing)


def select(scores: dict[str, np.ndarray], reference: str = REFERENCE, z: float = SELECTION_Z) -> str:
    """The candidate to keep, from each candidate's held-out scores per sample (higher is better, e.g. PSNR):
    ``reference`` unless another's scores, paired sample by sample, are higher on average by more than ``z``
    standard errors of the mean difference; then the one with the largest such gain."""
    names = list(scores)
    ref = reference if reference in scores else names[0]
    best, best_gain = ref, 0.0
    for n in names:
        diff = np.asarray(scores[n], dtype=np.float64) - np.asarray(scores[ref], dtype=np.float64)
        if n == ref or len(diff) < 2 or not np.isfinite(diff).all():
            continue
        gain, se = float(diff.mean()), float(diff.std(ddof=1) / np.sqrt(len(diff)))
        if gain > z * se and gain > best_gain:
            best, best_gain = n, gain
    return best


def cross_validate(dirs: np.ndarray, values: np.ndarray, names: Sequence[str] = AUTO_CANDIDATES,
                   column_weights: np.ndarray | None = None, n_folds: int | None = None) -> dict[str, np.ndarray]:
    """Per candidate, each sample's weighted squared error (n,) when its fold was held out and the
    candidate (λ chosen inside, on the rest) was fitted to the others; leave-one-out by default."""
    d = check_directions(dirs, "sample directions")
    y = np.asarray(values, dtype=np.float64)
    y = y[:, None] if y.ndim == 1 else y
    cw = np.ones(y.shape[1]) if column_weights is None else np.asarray(column_weights, dtype=np.float64)
    out = {n: np.zeros(len(d)) for n in names}
    for held in rotating_folds(len(d), min(len(d), 48) if n_folds is None else n_folds):
        train = np.setdiff1d(np.arange(len(d)), held)
        spaces: dict = {}
        for n in names:
            f, _ = fit_function(d[train], y[train], n, column_weights=cw, _spaces=spaces)
            out[n][held] = ((f(d[held]) - y[held]) ** 2) @ cw
    return out


def choose_function(dirs: np.ndarray, values: np.ndarray, names: Sequence[str] = AUTO_CANDIDATES,
                    column_weights: np.ndarray | None = None) -> tuple[str, DirectionFunction, dict[str, float]]:
    """The candidate :func:`select` keeps on :func:`cross_validate`'s held-out errors (as −10 log₁₀ of each
    sample's error), refitted to all samples; and every candidate's mean held-out score."""
    errors = cross_validate(dirs, values, names, column_weights)
    scores = {n: -10.0 * np.log10(np.maximum(e, 1e-300)) for n, e in errors.items()}
    name = select(scores)
    return name, fit_function(dirs, values, name, column_weights=column_weights)[0], \
        {n: float(v.mean()) for n, v in scores.items()}


# ---------------------------------------------------------------------------------------------------------
# Held-out PCA from the Gram matrix, and scoring every basis count and candidate.


def held_out_pca(gram: np.ndarray, train: np.ndarray, held: np.ndarray, k: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of the ``train`` images of a stack with Gram matrix ``gram`` (any common centring), top ``k``:
    training coefficients (t, k'), the ``held`` images' projections (h, k') and their squared distances (h,)
    from the training mean; k' ≤ k (eigenvalues at or below 10⁻⁶ λ_1 are dropped)."""
    kt = gram[np.ix_(train, train)]
    row = kt.mean(axis=0)
    grand = float(row.mean())
    centred = kt - row[:, None] - row[None, :] + grand
    lam, vec = top_eigenpairs(centred, k) if k else (np.zeros(0), np.zeros((len(train), 0)))
    kh = gram[np.ix_(train, held)]
    proj = ((kh - row[:, None]).T @ vec) / np.sqrt(lam) if len(lam) else np.zeros((len(held), 0))
    norm2 = gram[held, held] - 2.0 * kh.mean(axis=0) + grand
    return vec * np.sqrt(lam), proj, norm2


def rotating_folds(count: int, n_folds: int) -> list[np.ndarray]:
    """``n_folds`` held-out sets of every n_folds-th image (leave-one-out when n_folds = count)."""
    return [np.arange(f, count, n_folds) for f in range(n_folds)]


@dataclass(frozen=True)
class Validation:
    """Held-out squared error (linear YUV, summed over texels) per candidate and channel of every image when
    it was held out, for every basis count 0 … K_c: ``errors[name][c]`` is (m, K_c + 1)."""

    errors: dict[str, list[np.ndarray]]
    truncation: list[np.ndarray]
    folds: int


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    """Columns of ``a`` (h, j) extended to ``width`` by repeating the last one."""
    return np.concatenate([a, np.repeat(a[:, -1:], width - a.shape[1], axis=1)], axis=1)


def validate(grams: Sequence[np.ndarray], dirs: np.ndarray, kmax: Sequence[int],
             candidates: Sequence[Candidate] = CANDIDATES, n_folds: int | None = None,
             channel_weights: Sequence[float] = (1.0, 1.0, 1.0)) -> Validation:
    """Score every candidate at every basis count ≤ ``kmax`` per channel on held-out training images.

    ``grams`` are the channels' m×m Gram matrices, ``dirs`` the m light directions. Folds rotate over the
    images (leave-one-out by default, at most 48 folds)."""
    d = check_directions(dirs, "lights", "light")
    m = len(d)
    n_folds = min(m, 48) if n_folds is None else n_folds
    errors = {c.name: [np.zeros((m, k + 1)) for k in kmax] for c in candidates}
    truncation = [np.zeros((m, k + 1)) for k in kmax]
    for held in rotating_folds(m, n_folds):
        train = np.setdiff1d(np.arange(m), held)
        parts = [held_out_pca(g, train, held, min(k, len(train) - 1)) for g, k in zip(grams, kmax, strict=True)]
        coeffs = np.concatenate([p[0] for p in parts], axis=1)
        proj = np.concatenate([p[1] for p in parts], axis=1)
        edges = np.cumsum([0, *(p[0].shape[1] for p in parts)])
        # per held image and count: the part outside the training subset's basis
        trunc = [_pad(norm2[:, None] - np.concatenate([np.zeros((len(held), 1)), np.cumsum(pr ** 2, axis=1)], 1),
                      k + 1) for (_, pr, norm2), k in zip(parts, kmax, strict=True)]
        for c in range(len(kmax)):
            truncation[c][held] = trunc[c]
        spaces: dict = {}
        for cand in candidates:
            sq = np.zeros((len(held), 0))
            if coeffs.shape[1]:
                cw = np.repeat(np.asarray(channel_weights, dtype=np.float64), np.diff(edges))
                f, _ = fit_function(d[train], coeffs, cand, column_weights=cw, _spaces=spaces)
                sq = (proj - f(d[held])) ** 2
            for c, k in enumerate(kmax):
                cum = np.concatenate([np.zeros((len(held), 1)), np.cumsum(sq[:, edges[c]:edges[c + 1]], axis=1)], 1)
                errors[cand.name][c][held] = trunc[c] + _pad(cum, k + 1)
    return Validation(errors=errors, truncation=truncation, folds=n_folds)
