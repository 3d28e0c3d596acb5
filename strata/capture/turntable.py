"""Bundle adjustment of a turntable: every view is one camera looking at an object turned about one axis.

**Model.** In the frame of a reference view (index ``ref``), with the turntable's axis b (unit) through the
point q, view i sees the point Y (reference-camera coordinates) at

    x_c,i = Rot(b, θ_i) (Y − q) + q,        θ_ref = 0,

i.e. the object turned by θ_i about the axis in front of a camera that does not move (a camera carried on a
circle about a fixed object is the same motion seen from the object). Rot is Rodrigues' rotation. The
output frame puts its origin at q (X = Y − q), so the poses are R_i = Rot(b, θ_i), t_i = q: one axis, one
centre and one angle per view, instead of six free numbers per view. The pixel is u = π(k, x_c,i), the
COLMAP camera model of the view's camera (pinhole, simple radial, radial or OpenCV; the principal point is
held, the focal length(s) and distortion are refined).

**Why.** On a narrow field of view (Middlebury's dino: 11°) perspective is weak, and a ring joined from
partial models bends at its weakly linked views while its features still reproject to a fraction of a
pixel: the free adjustment does not converge there (COLMAP's 500 iterations end with NO_CONVERGENCE) and
the silhouettes of the views no longer agree (hull reprojection IoU 0.71). Tying all views to one axis
takes that bending away (docs/architecture.md, issue 17).

**Minimisation.** Σ_o ρ(‖π(k, x_c) − u_o‖²) + ‖c‖² over the angles, the axis (a two-parameter step
tangent to the unit sphere), q, the intrinsics and every point Y_j, by Levenberg–Marquardt with Cauchy
weights (IRLS, ρ(s²) = σ² log(1 + s²/σ²), σ = 1 px) and the points eliminated by the Schur complement (each
point's 3×3 block inverted), so the reduced system has one row per global parameter. The two gauge
freedoms (q may slide along b; Y and q may scale together) are held by c = κ (q·b, |q| − |q₀|) / |q₀|.
Derivatives are central differences, taken for all views (or cameras) at once, since each observation
depends on one view's angle and one camera's intrinsics only.

**Initialisation** (:func:`fit_turntable`) from free poses (R_i, t_i): A_i = R_i R_refᵀ should be Rot(b,
θ_i), so b is the principal direction of the rotation vectors of A_i, θ_i their component along b, and q the
least-squares solution of (I − A_i) q = t_i − A_i t_ref (minimum norm: q ⟂ b). Angles are defined modulo 2π.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

# Index of each model's principal point in COLMAP's parameter list (held fixed); the others are refined.
PRINCIPAL_POINT = {"SIMPLE_PINHOLE": (1, 2), "PINHOLE": (2, 3), "SIMPLE_RADIAL": (1, 2), "RADIAL": (1, 2),
                   "OPENCV": (2, 3)}
CAUCHY_SCALE = 1.0  # px: COLMAP's robust loss scale
GAUGE_WEIGHT = 100.0  # κ: the gauge residuals weigh as pixels; this holds the gauge without stiffening the rest
TOLERANCE = 1e-6  # stop when an iteration lowers the cost by less than this fraction
MIN_SPREAD = np.radians(10.0)  # the views' angles must span this much for the axis to be found


@dataclass(frozen=True)
class Turntable:
    """Axis b (unit) through q, both in the reference view's camera frame, and one angle per view."""

    axis: np.ndarray
    centre: np.ndarray
    angles: np.ndarray

    def rotations(self) -> np.ndarray:
        return rotations(self.axis, self.angles)


@dataclass(frozen=True)
class TurntableResult:
    """The adjusted turntable, each camera's parameters, the points (origin at q) and per-observation errors."""

    turntable: Turntable
    params: list[np.ndarray]
    points: np.ndarray  # X = Y − q
    errors: np.ndarray  # px, per observation
    iterations: int

    def poses(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """World → camera (R_i, t_i) of each view in the output frame: R_i = Rot(b, θ_i), t_i = q."""
        return [(r, self.turntable.centre.copy()) for r in self.turntable.rotations()]


def rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rot(b, θ) for each angle (Rodrigues), shape (n, 3, 3)."""
    b = np.asarray(axis, dtype=np.float64)
    k = np.array([[0.0, -b[2], b[1]], [b[2], 0.0, -b[0]], [-b[1], b[0], 0.0]])
    a = np.asarray(angles, dtype=np.float64)[:, None, None]
    return np.eye(3) + np.sin(a) * k + (1.0 - np.cos(a)) * (k @ k)


def fit_turntable(R: Sequence[np.ndarray], t: Sequence[np.ndarray], ref: int = 0) -> Turntable | None:
    """The turntable nearest to free poses (world → camera), or None when their angles span < 10°."""
    A = [r @ R[ref].T for r in R]
    c = [ti - a @ t[ref] for a, ti in zip(A, t, strict=True)]
    vecs = Rotation.from_matrix(np.array(A)).as_rotvec()  # angles in [0, π]: the later views' wrap round
    _, _, vt = np.linalg.svd(vecs)
    b = vt[0]
    angles = vecs @ b
    if np.ptp(angles) < MIN_SPREAD:
        return None
    rot = rotations(b, angles)
    q = np.linalg.lstsq(np.concatenate([np.eye(3) - r for r in rot]), np.concatenate(c), rcond=None)[0]
    angles = angles - angles[ref]
    return Turntable(b, q, angles)


def project(model: str, params: np.ndarray, x: np.ndarray) -> np.ndarray:
    """COLMAP's projection of camera-frame points ``x`` (M, 3) with per-row parameters ``params`` (M, k)."""
    u, v = x[:, 0] / x[:, 2], x[:, 1] / x[:, 2]
    p = params.T
    if model == "SIMPLE_PINHOLE":
        return np.column_stack([p[0] * u + p[1], p[0] * v + p[2]])
    if model == "PINHOLE":
        return np.column_stack([p[0] * u + p[2], p[1] * v + p[3]])
    r2 = u * u + v * v
    if model == "SIMPLE_RADIAL":
        d = 1.0 + p[3] * r2
        return np.column_stack([p[0] * d * u + p[1], p[0] * d * v + p[2]])
    if model == "RADIAL":
        d = 1.0 + p[3] * r2 + p[4] * r2 * r2
        return np.column_stack([p[0] * d * u + p[1], p[0] * d * v + p[2]])
    if model == "OPENCV":
        d = 1.0 + p[4] * r2 + p[5] * r2 * r2
        du = u * d + 2.0 * p[6] * u * v + p[7] * (r2 + 2.0 * u * u)
        dv = v * d + p[6] * (r2 + 2.0 * v * v) + 2.0 * p[7] * u * v
        return np.column_stack([p[0] * du + p[2], p[1] * dv + p[3]])
    raise ValueError(f"camera model {model} has no turntable projection")


def _scatter(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """Sums of ``values`` by ``index``: of scalars (``values`` shaped like ``index``; out (size,)) or of vectors
    (``index`` (M,), ``values`` (M, k); out (size, k))."""
    if values.shape == index.shape:
        return np.bincount(index.ravel(), values.ravel(), size)
    k = values.shape[-1]
    flat = (index[:, None] * k + np.arange(k)).ravel()
    return np.bincount(flat, values.ravel(), size * k).reshape(size, k)


def _scatter2(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """out[a, b] = Σ values[o, l, m] over (o, l, m) with rows[o, l] = a, cols[o, m] = b (a size × size matrix)."""
    index = rows[:, :, None] * size + cols[:, None, :]
    return np.bincount(index.ravel(), values.ravel(), size * size).reshape(size, size)


def _tangent(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = np.cross(b, [1.0, 0.0, 0.0] if abs(b[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(b, e1)


def adjust_turntable(model: str, params: Sequence[np.ndarray], view_camera: np.ndarray, views: np.ndarray,
                     point_index: np.ndarray, uv: np.ndarray, points: np.ndarray, start: Turntable,
                     ref: int = 0, iterations: int = 100) -> TurntableResult:
    """Refine ``start`` and the points Y (reference-camera frame, (N, 3)) against the observations.

    Observation o is point ``point_index[o]`` seen at ``uv[o]`` (COLMAP pixels) in view ``views[o]``, whose
    camera is ``view_camera[views[o]]`` with parameters ``params[camera]`` of COLMAP model ``model``.
    Observations of points behind their view's camera at the start are left out (their error is inf).
    """
    all_views, all_points, all_uv = views, point_index, uv
    Y0 = np.asarray(points, dtype=np.float64)
    start_rot = rotations(start.axis, start.angles)[views]
    active = np.einsum("mj,mj->m", start_rot[:, 2], Y0[point_index] - start.centre) + start.centre[2] > 0
    views, point_index, uv = views[active], point_index[active], uv[active]
    held = PRINCIPAL_POINT[model]
    free = [i for i in range(len(params[0])) if i not in held]
    cam_params = np.array(params, dtype=np.float64)
    n_views, n_cams, k = len(start.angles), len(cam_params), len(free)
    obs_cam = view_camera[views]
    # Global columns: angles (one per view, the reference's is a sink), axis step (2), q (3), intrinsics.
    P = n_views + 5 + n_cams * k
    sink = P
    cols = np.empty((len(views), 6 + k), dtype=np.int64)
    cols[:, 0] = np.where(views == ref, sink, views)
    cols[:, 1:6] = n_views + np.arange(5)
    cols[:, 6:] = n_views + 5 + obs_cam[:, None] * k + np.arange(k)
    order = np.argsort(point_index, kind="stable")
    n_pts = len(points)
    # All pairs (o, o') of observations of the same point, for the Schur complement.
    counts = np.bincount(point_index, minlength=n_pts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    sorted_pt = point_index[order]
    reps = counts[sorted_pt]
    first = np.repeat(order, reps)
    offs = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
    second = order[np.repeat(starts[sorted_pt], reps) + offs]

    def camera_points(angles, b, q, Y):
        return np.einsum("mij,mj->mi", rotations(b, angles)[views], Y[point_index] - q) + q

    def residuals(angles, b, q, cp, Y):
        return project(model, cp[obs_cam], camera_points(angles, b, q, Y)) - uv

    def robust(r):
        s2 = (r * r).sum(axis=1)
        return CAUCHY_SCALE**2 * np.log1p(s2 / CAUCHY_SCALE**2), 1.0 / (1.0 + s2 / CAUCHY_SCALE**2)

    rho0 = float(np.linalg.norm(start.centre)) or 1.0

    def gauge(b, q):
        return GAUGE_WEIGHT * np.array([q @ b, np.linalg.norm(q) - rho0]) / rho0

    def cost(r, b, q):
        return 0.5 * robust(r)[0].sum() + 0.5 * (gauge(b, q) ** 2).sum()

    angles, b, q, Y = start.angles.astype(np.float64).copy(), start.axis / np.linalg.norm(start.axis), \
        start.centre.astype(np.float64).copy(), np.asarray(points, dtype=np.float64).copy()
    scale = float(np.median(np.linalg.norm(Y - q, axis=1))) or 1.0
    r = residuals(angles, b, q, cam_params, Y)
    current = cost(r, b, q)
    lam = 1e-3
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 (the count is returned)
        e1, e2 = _tangent(b)
        _, w = robust(r)
        J = np.zeros((len(views), 2, 6 + k))
        h = 1e-6
        J[:, :, 0] = (residuals(angles + h, b, q, cam_params, Y) - residuals(angles - h, b, q, cam_params, Y)) / (2 * h)
        for j, e in enumerate((e1, e2)):
            bp, bm = b + h * e, b - h * e
            J[:, :, 1 + j] = (residuals(angles, bp / np.linalg.norm(bp), q, cam_params, Y)
                              - residuals(angles, bm / np.linalg.norm(bm), q, cam_params, Y)) / (2 * h)
        for j in range(3):
            d = np.zeros(3)
            d[j] = h * scale
            J[:, :, 3 + j] = (residuals(angles, b, q + d, cam_params, Y)
                              - residuals(angles, b, q - d, cam_params, Y)) / (2 * h * scale)
        for j, idx in enumerate(free):
            step = h * np.maximum(np.abs(cam_params[:, idx]), 1.0)
            cp, cm = cam_params.copy(), cam_params.copy()
            cp[:, idx] += step
            cm[:, idx] -= step
            J[:, :, 6 + j] = (residuals(angles, b, q, cp, Y) - residuals(angles, b, q, cm, Y)) / (
                2 * step[obs_cam])[:, None]
        Jp = np.empty((len(views), 2, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = h * scale
            Jp[:, :, j] = (residuals(angles, b, q, cam_params, Y + d)
                           - residuals(angles, b, q, cam_params, Y - d)) / (2 * h * scale)
        # Normal equations, camera block U (global columns + sink), point blocks V, coupling B per observation.
        Jw = J * w[:, None, None]
        JwT = Jw.transpose(0, 2, 1)
        U = _scatter2(cols, cols, JwT @ J, P + 1)
        eg = _scatter(cols, (JwT @ r[:, :, None])[:, :, 0], P + 1)
        JpwT = (Jp * w[:, None, None]).transpose(0, 2, 1)
        V = _scatter(point_index, (JpwT @ Jp).reshape(-1, 9), n_pts).reshape(n_pts, 3, 3)
        ep = _scatter(point_index, (JpwT @ r[:, :, None])[:, :, 0], n_pts)
        B = JwT @ Jp
        g = gauge(b, q)
        Jg = np.zeros((2, P + 1))
        Jg[0, n_views:n_views + 2] = [q @ e1, q @ e2]
        Jg[0, n_views + 2:n_views + 5] = b
        Jg[1, n_views + 2:n_views + 5] = q / np.linalg.norm(q)
        Jg *= GAUGE_WEIGHT / rho0
        U += Jg.T @ Jg
        eg += Jg.T @ g
        while True:
            Ud = U + lam * np.diag(np.diag(U)) + 1e-12 * np.eye(P + 1)
            Vd = V + lam * (V * np.eye(3)) + 1e-12 * scale**-2 * np.eye(3)
            Vinv = np.linalg.inv(Vd)
            BV = B @ Vinv[point_index]  # (M, L, 3)
            S = Ud - _scatter2(cols[first], cols[second], BV[first] @ B[second].transpose(0, 2, 1), P + 1)
            rhs = -eg + _scatter(cols, (BV @ ep[point_index][:, :, None])[:, :, 0], P + 1)
            S, rhs = S[:P, :P], rhs[:P]
            try:
                dg = np.linalg.solve(S, rhs)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            dg_full = np.append(dg, 0.0)
            back = -ep.copy()
            back -= _scatter(point_index, (B.transpose(0, 2, 1) @ dg_full[cols][:, :, None])[:, :, 0], n_pts)
            dY = np.einsum("nij,nj->ni", Vinv, back)
            n_angles = angles + dg[:n_views] * (np.arange(n_views) != ref)
            nb = b + dg[n_views] * e1 + dg[n_views + 1] * e2
            nb /= np.linalg.norm(nb)
            nq = q + dg[n_views + 2:n_views + 5]
            ncp = cam_params.copy()
            ncp[:, free] += dg[n_views + 5:].reshape(n_cams, k)
            nY = Y + dY
            nr = residuals(n_angles, nb, nq, ncp, nY)
            # A step that takes a point behind (or onto the plane of) a camera that sees it is refused.
            ahead = camera_points(n_angles, nb, nq, nY)[:, 2].min() > 1e-6 * scale
            new = cost(nr, nb, nq) if ahead else np.inf
            if np.isfinite(new) and new < current:
                break
            lam *= 4.0
            if lam > 1e12:
                break
        if not (np.isfinite(new) and new < current):
            break
        decrease = (current - new) / max(current, 1e-300)
        angles, b, q, cam_params, Y, r, current = n_angles, nb, nq, ncp, nY, nr, new
        lam = max(lam / 3.0, 1e-9)
        if decrease < TOLERANCE:
            break
    x = np.einsum("mij,mj->mi", rotations(b, angles)[all_views], Y[all_points] - q) + q
    errors = np.linalg.norm(project(model, cam_params[view_camera[all_views]], x) - all_uv, axis=1)
    errors[x[:, 2] <= 0] = np.inf
    return TurntableResult(Turntable(b, q, angles), [c for c in cam_params], Y - q, errors, done)
