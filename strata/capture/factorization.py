"""Orthographic and weak-perspective structure from motion by factorization (thesis §3.1).

Camera model. Frame f sees world point X_n at image position

    x_fn = s_f i_f · X_n + a_f,        y_fn = s_f j_f · X_n + b_f,

with i_f, j_f orthonormal (the camera's image axes in world coordinates), s_f = 1 under orthography
(Tomasi & Kanade, "Shape and motion from image streams under orthography: a factorization method", IJCV 9(2),
1992) and a free per-frame scale under weak perspective (Poelman & Kanade, "A paraperspective factorization
method for shape and motion recovery", IEEE PAMI 19(3), 1997).

Affine factorization. Stacking x rows then y rows gives the 2M×N measurement matrix W = M̂ Ŝ + t 1ᵀ: motion
M̂ (2M×3), shape Ŝ (3×N), per-row translation t. With every point in every frame, t is the per-frame mean of the
points (the centroid's image) and the registered matrix W − t 1ᵀ has rank 3; its truncated SVD U Σ Vᵀ gives
M̂ = U Σ^½, Ŝ = Σ^½ Vᵀ, the best rank-3 fit in the least-squares sense. With missing entries the same fit is
found by alternating least squares over the visible entries only: rows [M̂ | t] given Ŝ (a 4×4 solve per row),
then columns of Ŝ given [M̂ | t] (3×3 per point), initialised from the SVD of the matrix with missing entries
filled by their frame's mean; the converged fit is then re-balanced by an SVD of M̂ Ŝ.

Robustness (IRLS, then decisions per entry). In robust mode every sweep reweights the visible entries by
Cauchy weights w = 1 / (1 + (r / (2.385 σ̂))²) of their current residual r, with σ̂ = 1.4826 · median |r| (the
MAD scale). After convergence an *entry* (a point in one frame) whose 2-D residual exceeds max(4 σ̂, 1 px) is
an outlier (a clean one does so with probability e⁻⁸): a tracker that jumps for a frame or two spoils those
entries, not the point, so they become missing and the point stays. A point more than half of whose visible
entries are outliers is a bad track (``inliers`` false): it takes no part in the final fit and is then
triangulated from its remaining entries. The final fit uses the inlier points' good entries with unit
weights; ``outlier_entries`` counts the entries set aside, those of the bad tracks included.

Degeneracy. Let σ_k be the singular values of the registered measurement matrix (missing entries filled from the
fit, outlier points left out), σ̂ the RMS of the rank-3 residual and e = σ̂ √(visible fraction) (√(2M) + √N) the
expected largest singular value of that much pure noise (the Marchenko–Pastur edge). If σ₃ < 10⁻⁸ σ₁ or
σ₃ < 2 e, the third dimension is not above the noise: the points are coplanar or collinear (or the camera barely
rotates) and the shape is not recoverable, :class:`InputError` on ``structure``.

Metric upgrade. M̂ Ŝ = (M̂ Q)(Q⁻¹ Ŝ) for any invertible Q; the metric motion rows s_f i_f = m̂_f Q and
s_f j_f = m̂_{M+f} Q must satisfy, with the symmetric L = Q Qᵀ (6 unknowns),

    orthographic:      m̂_f L m̂_fᵀ = 1,  m̂_{M+f} L m̂_{M+f}ᵀ = 1,  m̂_f L m̂_{M+f}ᵀ = 0;
    weak perspective:  m̂_f L m̂_fᵀ − m̂_{M+f} L m̂_{M+f}ᵀ = 0,  m̂_f L m̂_{M+f}ᵀ = 0,  and s_1 = 1.

These are linear in L: least squares (orthographic) or the null vector of the homogeneous system rescaled so the
first frame's scale is 1 (weak perspective). L is projected to the nearest positive-definite matrix if needed
(eigenvalues clipped), Q = chol(L), and Q (9 parameters) is then refined by nonlinear least squares
(:func:`scipy.optimize.least_squares`, Levenberg–Marquardt) on the same constraints written in Q (weak
perspective: normalised by the frame's scale, (|i|² − |j|²)/(|i|² + |j|²) and 2 i·j/(|i|² + |j|²)). For the
orthographic model the residuals are linear in L, so when L needed no clipping the linear solution already is
the optimum and the refinement leaves it; it matters when L was clipped and for the normalised weak-perspective
residuals (hotel: orthonormality error 0.00096 → 0.00086).
``orthonormality_error`` is the worst |i·i − 1|, |j·j − 1|, |i·j| over frames at that point (rows divided by
the frame's scale under weak perspective). Each frame's [i; j] is then replaced by its nearest matrix with
orthonormal rows (polar decomposition), the third rotation row is i × j, and points and translations are re-fitted
by least squares to those metric cameras, so ``residual_rms`` is the error of the model actually written.

Model choice (``model="auto"``). Both models are fitted and compared by the Bayesian information criterion on
the orthographic fit's n used coordinates: weak perspective has M − 1 more parameters (the scales), so it is
chosen when n ln(RSS_orthographic / RSS_weak) > (M − 1) ln n. On orthographic tracks the extra scales buy about
(M − 1) σ² of residual, ln n times too little; a zoom of a few per cent buys far more (synthetic, 0.5 px noise:
±10 % scale leaves 2.2 px of orthographic residual against 0.47 px).

Gauge. The world frame is the first camera's: R_1 = I (so det R_1 = +1 and every R_f is a proper rotation), the
origin is the inlier points' centroid, and (weak perspective) s_1 = 1. Under (weak) orthography a depth reversal
(X_z → −X_z with the cameras mirrored, Necker reversal) fits the images exactly as well; we pick the one with
Σ_f (R_f[0, 2] + R_f[1, 2]) ≥ 0, a fixed convention, not a measurement.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from strata.capture.tracks import Tracks
from strata.core import fields
from strata.core.errors import InputError
from strata.core.jsonio import read_json
from strata.core.outputs import atomic_path

MODELS = ("orthographic", "weak-perspective")
CHOICES = ("auto", *MODELS)
CAUCHY_C = 2.385  # 95 % asymptotic efficiency of the Cauchy estimator under Gaussian noise
# An entry is an outlier past this many σ̂ of its 2-D residual: |r|²/σ² is χ²(2), so a clean entry passes it
# with probability 1 − e^(−8) (3 in 10 000).
ENTRY_OUTLIER_SIGMAS = 4.0
OUTLIER_MIN_PX = 1.0
PLANAR_NEGLIGIBLE, PLANAR_NOISE = 1e-8, 2.0


@dataclass(frozen=True, eq=False)
class SfmResult:
    """Recovered shape and motion; image position = scale_f · R_f[:2] @ X + t_f (pixels, Strata's convention)."""

    points: np.ndarray  # (N, 3)
    rotations: np.ndarray  # (M, 3, 3): rows = image x axis, image y axis, their cross product (in world)
    translations: np.ndarray  # (M, 2) pixels: the world origin's image
    scales: np.ndarray  # (M,) all 1 for orthographic
    residual_rms: float  # px, over inlier visible entries
    inliers: np.ndarray  # (N,) bool
    model: str
    orthonormality_error: float
    outlier_entries: int = 0  # visible entries set aside by the robust fit
    residual_count: int = 0  # image coordinates behind residual_rms (not stored in SFM.json)

    @property
    def frames(self) -> int:
        return self.rotations.shape[0]

    def project(self, points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """M×N image x and y of ``points`` (default: the recovered points)."""
        pts = self.points if points is None else np.asarray(points, dtype=np.float64)
        proj = np.einsum("f,fkc,nc->fkn", self.scales, self.rotations[:, :2], pts) + self.translations[:, :, None]
        return proj[:, 0], proj[:, 1]

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "residual_rms_px": float(self.residual_rms),
            "orthonormality_error": float(self.orthonormality_error),
            "frames": [{"R": r.tolist(), "t": t.tolist(), "scale": float(s)}
                       for r, t, s in zip(self.rotations, self.translations, self.scales, strict=True)],
            "points": self.points.tolist(),
            "inliers": [bool(v) for v in self.inliers],
            "outlier_entries": int(self.outlier_entries),
        }

    @classmethod
    def from_dict(cls, doc: dict, source: str | os.PathLike = "SFM.json") -> SfmResult:
        doc = fields.json_object(doc, source, "SFM")
        model = doc.get("model", fields.MISSING)
        if model not in MODELS:
            raise InputError(source, "model", f"expected one of {', '.join(MODELS)}, got {fields.shown(model)}")
        rotations, translations, scales = [], [], []
        for i, frame in enumerate(fields.json_list(doc.get("frames", fields.MISSING), source, "frames")):
            frame = fields.json_object(frame, source, f"frames[{i}]")
            rotations.append(fields.matrix(frame.get("R", fields.MISSING), source, f"frames[{i}].R", (3, 3)))
            translations.append(fields.vector(frame.get("t", fields.MISSING), source, f"frames[{i}].t", 2))
            scales.append(fields.number(frame.get("scale", 1.0), source, f"frames[{i}].scale", positive=True))
        points = fields.numbers(doc.get("points", fields.MISSING), source, "points", (None, 3))
        inliers = fields.json_list(doc.get("inliers", [True] * len(points)), source, "inliers", length=len(points))
        if not all(isinstance(v, bool) for v in inliers):
            raise InputError(source, "inliers", "expected true or false for each point")
        rms, ortho = (_diagnostic(doc, key, source) for key in ("residual_rms_px", "orthonormality_error"))
        flagged = fields.integer(doc.get("outlier_entries", 0), source, "outlier_entries", minimum=0)
        return cls(points, np.array(rotations).reshape(-1, 3, 3), np.array(translations).reshape(-1, 2),
                   np.array(scales), rms, np.array(inliers, dtype=bool), model, ortho, flagged)


def _diagnostic(doc: dict, key: str, source: str | os.PathLike) -> float:
    """A fit diagnostic of SFM.json: a finite number, or NaN (written as such, or absent) where not computed."""
    value = doc.get(key, math.nan)
    return math.nan if isinstance(value, float) and math.isnan(value) else fields.number(value, source, key)


def write_sfm(path: str | os.PathLike, result: SfmResult) -> Path:
    """Write SFM.json atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(result.to_dict()))
    return path


def read_sfm(path: str | os.PathLike) -> SfmResult:
    path = Path(path)
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise InputError(path, "SFM", "expected a JSON object")
    return SfmResult.from_dict(doc, path)


def align_similarity(a: np.ndarray, b: np.ndarray, allow_reflection: bool = False
                     ) -> tuple[float, np.ndarray, np.ndarray]:
    """Scale s, rotation R, translation t minimising Σ |s R a_n + t − b_n|² (Umeyama 1991); a, b are (N, 3).

    ``allow_reflection`` lets R be any orthogonal matrix (needed to compare with a depth-reversed solution)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    ac, bc = a - ma, b - mb
    cov = bc.T @ ac / len(a)
    u, d, vt = np.linalg.svd(cov)
    sign = np.ones(3)
    if not allow_reflection and np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2] = -1.0
    rot = u @ np.diag(sign) @ vt
    var_a = (ac ** 2).sum() / len(a)
    scale = float((d * sign).sum() / var_a) if var_a > 0 else 1.0
    return scale, rot, mb - scale * rot @ ma


# --- affine fit -------------------------------------------------------------------------------------------------

def _solve_batched(g: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve g[k] x[k] = rhs[k], with a tiny ridge so an unconstrained row stays finite."""
    ridge = 1e-12 * np.maximum(np.trace(g, axis1=1, axis2=2), 1e-300)
    g = g + ridge[:, None, None] * np.eye(g.shape[1])
    return np.linalg.solve(g, rhs[..., None])[..., 0]


def _rows_step(w0: np.ndarray, wt: np.ndarray, shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motion rows and translations given the shape (3×N): a weighted 4-parameter fit per row."""
    b = np.vstack([shape, np.ones((1, shape.shape[1]))])
    g = (wt[:, None, :] * b[None]) @ b.T
    rhs = (wt * w0) @ b.T
    a = _solve_batched(g, rhs)
    return a[:, :3], a[:, 3]


def _cols_step(w0: np.ndarray, wt: np.ndarray, motion: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shape columns given motion (2M×3) and translations: a weighted 3-parameter fit per point."""
    g = (wt.T[:, None, :] * motion.T[None]) @ motion
    rhs = (wt * (w0 - t[:, None])).T @ motion
    return _solve_batched(g, rhs).T


def _balanced(motion: np.ndarray, shape: np.ndarray, t: np.ndarray, centre_cols: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Move the origin to the centroid of ``centre_cols`` and re-split M̂ Ŝ by its SVD; also its singular values."""
    c = shape[:, centre_cols].mean(axis=1)
    shape = shape - c[:, None]
    t = t + motion @ c
    qm, rm = np.linalg.qr(motion)
    u, s, vt = np.linalg.svd(rm @ shape, full_matrices=False)
    root = np.sqrt(s)
    return qm @ u * root, root[:, None] * vt, t, s


def _fit_affine(w0: np.ndarray, wt: np.ndarray, init: tuple[np.ndarray, np.ndarray] | None, sweeps: int,
                robust: bool, on_sweep: Callable[[], None] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rank-3 affine fit W ≈ M̂ Ŝ + t 1ᵀ over entries with weight ``wt`` > 0 (ALS; IRLS when ``robust``).

    Returns motion, shape, translations and the final per-entry weights."""
    vis = wt > 0
    cols = vis.all(axis=0)
    if not robust and np.isin(wt, (0.0, 1.0)).all() and (cols | ~vis.any(axis=0)).all() and cols.sum() >= 4:
        # Every used point seen in every frame with unit weight: the SVD of the registered matrix is the fit.
        t = w0[:, cols].mean(axis=1)
        u, s, vt = np.linalg.svd(w0[:, cols] - t[:, None], full_matrices=False)
        motion = u[:, :3] * np.sqrt(s[:3])
        shape = np.zeros((3, w0.shape[1]))
        shape[:, cols] = np.sqrt(s[:3])[:, None] * vt[:3]
        return motion, shape, t, wt
    if init is None:
        rowmean = (w0 * vis).sum(axis=1) / np.maximum(vis.sum(axis=1), 1)
        filled = np.where(vis, w0, rowmean[:, None]) - rowmean[:, None]
        u, s, vt = np.linalg.svd(filled, full_matrices=False)
        motion, shape, t = u[:, :3] * np.sqrt(s[:3]), np.sqrt(s[:3])[:, None] * vt[:3], rowmean
        motion, t = _rows_step(w0, wt, shape)
    else:
        motion, shape = init
        motion, t = _rows_step(w0, wt, shape)
    weights = wt.astype(np.float64)
    prev = np.inf
    for _ in range(sweeps):
        shape = _cols_step(w0, weights, motion, t)
        motion, t = _rows_step(w0, weights, shape)
        r = np.where(vis, w0 - motion @ shape - t[:, None], 0.0)
        if robust:
            sigma = max(1.4826 * float(np.median(np.abs(r[vis]))), 1e-9)
            weights = wt / (1.0 + (r / (CAUCHY_C * sigma)) ** 2)
            cost = float((wt * np.log1p((r / (CAUCHY_C * sigma)) ** 2)).sum()) * sigma ** 2
        else:
            cost = float((weights * r * r).sum())
        if on_sweep is not None:
            on_sweep()
        if np.isfinite(prev) and abs(prev - cost) <= 1e-10 * max(prev, 1e-300):
            break
        prev = cost
    return motion, shape, t, weights


# --- metric upgrade ---------------------------------------------------------------------------------------------

def _quad_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rows g with g · l = a L bᵀ for l = (L11, L12, L13, L22, L23, L33)."""
    return np.stack([a[:, 0] * b[:, 0], a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0], a[:, 0] * b[:, 2] + a[:, 2] * b[:, 0],
                     a[:, 1] * b[:, 1], a[:, 1] * b[:, 2] + a[:, 2] * b[:, 1], a[:, 2] * b[:, 2]], axis=1)


def _sym(l6: np.ndarray) -> np.ndarray:
    a, b, c, d, e, f = l6
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def _constraint_residuals(q: np.ndarray, mi: np.ndarray, mj: np.ndarray, model: str) -> np.ndarray:
    i, j = mi @ q, mj @ q
    ii, jj, ij = (i * i).sum(1), (j * j).sum(1), (i * j).sum(1)
    if model == "orthographic":
        return np.concatenate([ii - 1.0, jj - 1.0, ij])
    tot = ii + jj
    return np.concatenate([(ii - jj) / tot, 2.0 * ij / tot, [tot[0] / 2.0 - 1.0]])


def orthonormality(i: np.ndarray, j: np.ndarray, model: str) -> float:
    """Worst |i·i − 1|, |j·j − 1|, |i·j| over frames (rows divided by the frame's scale under weak perspective)."""
    ii, jj, ij = (i * i).sum(1), (j * j).sum(1), (i * j).sum(1)
    if model == "weak-perspective":
        s2 = (ii + jj) / 2.0
        ii, jj, ij = ii / s2, jj / s2, ij / s2
    return float(np.max(np.abs(np.concatenate([ii - 1.0, jj - 1.0, ij]))))


def metric_upgrade(motion: np.ndarray, model: str = "orthographic", source: str | os.PathLike = "tracks"
                   ) -> np.ndarray:
    """The 3×3 Q making the affine motion rows (2M×3, x rows then y rows) metric (see module docstring)."""
    m = motion.shape[0] // 2
    mi, mj = motion[:m], motion[m:]
    if model == "orthographic":
        g = np.vstack([_quad_rows(mi, mi), _quad_rows(mj, mj), _quad_rows(mi, mj)])
        rhs = np.concatenate([np.ones(2 * m), np.zeros(m)])
        l6 = np.linalg.lstsq(g, rhs, rcond=None)[0]
    else:
        g = np.vstack([_quad_rows(mi, mi) - _quad_rows(mj, mj), _quad_rows(mi, mj)])
        l6 = np.linalg.svd(g)[2][-1]
        fix = (_quad_rows(mi[:1], mi[:1]) + _quad_rows(mj[:1], mj[:1]))[0] @ l6 / 2.0
        if abs(fix) < 1e-300:
            raise InputError(source, "structure", "weak-perspective metric upgrade failed: first frame has no scale")
        l6 = l6 / fix
    lmat = _sym(l6)
    vals, vecs = np.linalg.eigh(lmat)
    if vals.min() <= 1e-9 * abs(vals).max():
        vals = np.maximum(vals, 1e-6 * max(vals.max(), 1e-300))
        lmat = (vecs * vals) @ vecs.T
    q0 = np.linalg.cholesky(lmat)
    fit = least_squares(lambda p: _constraint_residuals(p.reshape(3, 3), mi, mj, model), q0.ravel(), method="lm",
                        xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=2000)
    return fit.x.reshape(3, 3)


def _nearest_orthonormal_rows(p: np.ndarray) -> np.ndarray:
    """(M, 2, 3) → nearest matrices with orthonormal rows (polar factor)."""
    u, _, vt = np.linalg.svd(p, full_matrices=False)
    return u @ vt


# --- metric refit -----------------------------------------------------------------------------------------------

def _refit_structure(w0: np.ndarray, used: np.ndarray, inl: np.ndarray, proj: np.ndarray, sweeps: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Points (3×N) and translations (2M) for fixed projection rows ``proj`` (2M×3) by alternating LS.

    Translations use inlier points only; every point is then triangulated from its ``used`` entries (the
    visible ones less the outlier entries)."""
    wt_in = (used & inl[None, :]).astype(np.float64)
    wt_all = used.astype(np.float64)
    t = (w0 * wt_in).sum(1) / np.maximum(wt_in.sum(1), 1)
    pts = _cols_step(w0, wt_all, proj, t)
    for _ in range(sweeps):
        new_t = (wt_in * (w0 - proj @ pts)).sum(1) / np.maximum(wt_in.sum(1), 1)
        pts = _cols_step(w0, wt_all, proj, new_t)
        done = np.max(np.abs(new_t - t)) < 1e-10
        t = new_t
        if done:
            break
    c = pts[:, inl].mean(axis=1)
    return pts - c[:, None], t + proj @ c


# --- driver -----------------------------------------------------------------------------------------------------

def _check_structure(w0: np.ndarray, vis: np.ndarray, motion: np.ndarray, shape: np.ndarray, t: np.ndarray,
                     cols: np.ndarray, source: object) -> None:
    pred = motion @ shape + t[:, None]
    filled = np.where(vis, w0, pred)[:, cols]
    filled = filled - filled.mean(axis=1, keepdims=True)
    s = np.linalg.svd(filled, compute_uv=False)
    s = np.concatenate([s, np.zeros(4)])
    rows, n = filled.shape
    seen = int(vis[:, cols].sum())
    sigma = np.sqrt((s[3:] ** 2).sum() / max(seen - 3 * (rows + n), 1))  # residual noise of the rank-3 fit
    edge = sigma * np.sqrt(seen / filled.size) * (np.sqrt(rows) + np.sqrt(n))  # top singular value of pure noise
    if s[0] <= 0 or s[2] < PLANAR_NEGLIGIBLE * s[0] or s[2] < PLANAR_NOISE * edge:
        raise InputError(source, "structure", f"the points are planar or collinear (or the camera barely rotates): "
                         f"3rd singular value {s[2]:.3g} is {s[2] / max(s[0], 1e-300):.2g} of the 1st and not clearly "
                         f"above the noise level {edge:.3g}, so the shape has rank < 3")


def factorize(tracks: Tracks, model: str = "auto", robust: bool = True, iterations: int = 200,
              source: str | os.PathLike = "tracks", on_sweep: Callable[[], None] | None = None) -> SfmResult:
    """Shape and motion from ``tracks`` (see the module docstring) under ``model`` (``"auto"``: the one the
    information criterion prefers); ``iterations`` bounds the ALS/IRLS sweeps.

    Raises :class:`InputError` for invalid tracks, a frame seeing fewer than 4 points, or planar/collinear
    structure."""
    if model not in CHOICES:
        raise InputError(source, "model", f"expected one of {', '.join(CHOICES)}, got {model!r}")
    tracks = tracks.validated(source)  # once, for both fits of "auto"
    if model != "auto":
        return _factorize(tracks, model, robust, iterations, source, on_sweep)
    ortho = _factorize(tracks, "orthographic", robust, iterations, source, on_sweep)
    weak = _factorize(tracks, "weak-perspective", robust, iterations, source, on_sweep)
    return weak if prefers_weak_perspective(ortho, weak, tracks.frames) else ortho


def prefers_weak_perspective(ortho: SfmResult, weak: SfmResult, frames: int) -> bool:
    """The module docstring's BIC test: do the per-frame scales explain enough more to pay for themselves?"""
    n = ortho.residual_count
    if weak.residual_rms <= 0:
        return ortho.residual_rms > 0
    gain = n * 2.0 * math.log(max(ortho.residual_rms, 1e-300) / weak.residual_rms)  # n ln(RSS_o / RSS_w)
    return gain > (frames - 1) * math.log(max(n, 2))


def _factorize(tracks: Tracks, model: str, robust: bool, iterations: int, source: str | os.PathLike,
               on_sweep: Callable[[], None] | None) -> SfmResult:
    vis = tracks.visible
    per_frame = vis.sum(axis=1)
    if (per_frame < 4).any():
        f = int(np.argmax(per_frame < 4))
        raise InputError(source, f"frames[{f}]", f"sees {per_frame[f]} points; factorization needs at least 4")
    m, n = tracks.frames, tracks.points
    w0 = np.nan_to_num(tracks.measurement_matrix())
    vis2 = np.vstack([vis, vis])
    wt = vis2.astype(np.float64)
    inliers = np.ones(n, dtype=bool)
    good = vis  # (M, N): the entries the final fit uses

    motion, shape, t, _ = _fit_affine(w0, wt, None, iterations, False, on_sweep)
    if robust:
        motion, shape, t, _ = _fit_affine(w0, wt, (motion, shape), iterations, True, on_sweep)
        r = np.where(vis2, w0 - motion @ shape - t[:, None], 0.0)
        sigma = 1.4826 * float(np.median(np.abs(r[vis2])))
        limit = max(ENTRY_OUTLIER_SIGMAS * sigma, OUTLIER_MIN_PX)
        kept = vis & (r[:m] ** 2 + r[m:] ** 2 <= limit ** 2)
        track_ok = kept.sum(axis=0) * 2 >= vis.sum(axis=0)  # at most half of a point's entries spoilt
        usable = kept & track_ok[None, :]
        if track_ok.sum() < 4 or usable.sum(axis=1).min() < 4:
            pass  # too few left to decide: keep the robust fit with every entry
        else:
            inliers, good = track_ok, kept
            keep = np.vstack([usable, usable]).astype(np.float64)
            motion, shape, t, _ = _fit_affine(w0, keep, (motion, shape), iterations, False, on_sweep)
            if not usable.all():
                shape = _cols_step(w0, np.vstack([kept, kept]).astype(np.float64), motion, t)
    good2 = np.vstack([good, good])
    motion, shape, t, _ = _balanced(motion, shape, t, inliers)
    _check_structure(w0, good2, motion, shape, t, inliers, source)

    q = metric_upgrade(motion, model, source)
    mm = motion @ q
    ortho = orthonormality(mm[:m], mm[m:], model)
    rows = np.stack([mm[:m], mm[m:]], axis=1)  # (M, 2, 3)
    scales = np.ones(m) if model == "orthographic" else np.sqrt((rows ** 2).sum(axis=(1, 2)) / 2.0)
    ortho_rows = _nearest_orthonormal_rows(rows / scales[:, None, None])
    rot = np.concatenate([ortho_rows, np.cross(ortho_rows[:, 0], ortho_rows[:, 1])[:, None]], axis=1)
    # Gauge: world = first camera's frame; depth sign by convention (see docstring).
    rot = rot @ rot[0].T
    if (rot[:, 0, 2] + rot[:, 1, 2]).sum() < 0:
        flip = np.diag([1.0, 1.0, -1.0])
        rot = flip @ rot @ flip  # mirror the cameras' depth: rows i, j get z negated, k = i × j follows
    if model == "weak-perspective":
        scales = scales / scales[0]
    proj = np.concatenate([scales[:, None] * rot[:, 0], scales[:, None] * rot[:, 1]])
    pts, t = _refit_structure(w0, good2, inliers, proj, iterations)
    used = good2 & inliers[None, :]
    r = np.where(used, w0 - proj @ pts - t[:, None], 0.0)
    residual = float(np.sqrt((r * r).sum() / used.sum()))
    flagged = int(vis.sum() - (good & inliers[None, :]).sum())
    return SfmResult(points=pts.T.copy(), rotations=rot, translations=np.stack([t[:m], t[m:]], axis=1),
                     scales=scales, residual_rms=residual, inliers=inliers, model=model, orthonormality_error=ortho,
                     outlier_entries=flagged, residual_count=int(used.sum()))
