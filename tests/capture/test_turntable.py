"""The turntable adjustment: one axis, one centre, one angle per view, fitted to features (no pycolmap needed).

A synthetic turntable at a narrow field of view, its free poses disturbed (as a bent ring from partial models
is), must come back: poses, focal length and points, with errors at the noise level.
"""

from __future__ import annotations

import numpy as np
import pytest

from strata.capture.turntable import Turntable, adjust_turntable, fit_turntable, rotations


def _wrapped(a: np.ndarray) -> np.ndarray:
    """Angles in (−π, π] (a turntable's angles are defined modulo 2π)."""
    return np.angle(np.exp(1j * np.asarray(a)))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return rotations(axis / np.linalg.norm(axis), np.array([angle]))[0]


def _scene(seed: int = 0, views: int = 12, noise: float = 0.3):
    """A turntable 10 units from a camera with f = 3000 px on 640×480 (12° field of view), 400 points."""
    rng = np.random.default_rng(seed)
    axis = np.array([0.05, -1.0, 0.3])
    axis /= np.linalg.norm(axis)
    centre = np.array([0.0, 0.0, 10.0])
    centre -= (centre @ axis) * axis  # the gauge: q ⟂ b
    angles = np.linspace(0.0, 2 * np.pi, views, endpoint=False) + rng.normal(0, 0.02, views)
    angles[0] = 0.0
    truth = Turntable(axis, centre, angles)
    Y = np.array([0.0, 0.0, 10.0]) + rng.uniform(-0.8, 0.8, (400, 3))  # reference-camera frame
    params = np.array([3000.0, 320.0, 240.0])
    rot = truth.rotations()
    facing = rng.uniform(0, 2 * np.pi, len(Y))  # each point faces one direction of the ring
    views_of, points_of, uv = [], [], []
    for v in range(views):
        x = (Y - centre) @ rot[v].T + centre
        px = params[0] * x[:, :2] / x[:, 2:] + params[1:]
        seen = np.flatnonzero(np.cos(angles[v] - facing) > 0)  # the half of the ring it faces sees it
        views_of += [v] * len(seen)
        points_of += list(seen)
        uv.append(px[seen] + rng.normal(0, noise, (len(seen), 2)))
    return truth, Y, params, np.array(views_of), np.array(points_of), np.concatenate(uv)


def _free_poses(truth: Turntable, rng: np.random.Generator, degrees: float, shift: float):
    """World → camera poses of the turntable in the reference frame, each turned and moved a little."""
    R, t = [], []
    for r in truth.rotations():
        turn = _axis_rotation(rng.normal(size=3), np.radians(degrees))
        R.append(turn @ r)
        t.append(turn @ (truth.centre - r @ truth.centre) + rng.normal(0, shift, 3))
    R[0], t[0] = np.eye(3), np.zeros(3)  # the reference view defines the frame
    return R, t


def test_fit_recovers_an_exact_turntable() -> None:
    truth, *_ = _scene()
    R = list(truth.rotations())
    t = [truth.centre - r @ truth.centre for r in R]
    fit = fit_turntable(R, t)
    assert fit is not None
    sign = np.sign(fit.axis @ truth.axis)
    assert np.allclose(sign * fit.axis, truth.axis, atol=1e-9)
    assert np.allclose(_wrapped(sign * fit.angles - truth.angles), 0, atol=1e-9)
    assert np.allclose(fit.centre, truth.centre, atol=1e-8)


def test_fit_refuses_views_that_do_not_turn() -> None:
    R = [_axis_rotation(np.array([0.0, 1.0, 0.0]), np.radians(a)) for a in (0.0, 2.0, 4.0)]
    assert fit_turntable(R, [np.zeros(3)] * 3) is None


@pytest.mark.parametrize("seed", [0, 1])
def test_adjustment_straightens_disturbed_poses(seed: int) -> None:
    truth, Y, params, views, points, uv = _scene(seed)
    rng = np.random.default_rng(seed + 10)
    R, t = _free_poses(truth, rng, degrees=0.3, shift=0.05)
    start = fit_turntable(R, t)
    assert start is not None
    result = adjust_turntable("SIMPLE_PINHOLE", [params * [1.04, 1, 1]], np.zeros(len(R), dtype=np.int64), views,
                              points, uv, Y + rng.normal(0, 0.02, Y.shape), start)
    # The errors come down to the noise (0.3 px per coordinate: mean norm ≈ 0.38 px), the focal length back.
    assert np.median(result.errors) < 0.45 and np.isfinite(result.errors).all()
    assert abs(result.params[0][0] / 3000.0 - 1) < 0.003
    assert np.allclose(result.params[0][1:], [320.0, 240.0])  # the principal point is held
    sign = np.sign(result.turntable.axis @ truth.axis)
    assert np.degrees(np.arccos(min(1.0, sign * result.turntable.axis @ truth.axis))) < 0.1
    assert np.abs(np.degrees(_wrapped(sign * result.turntable.angles - truth.angles))).max() < 0.1
    # The poses in the output frame are R_i = Rot(b, θ_i), t_i = q, and reproject the points they return.
    (R0, t0), (R5, t5) = result.poses()[0], result.poses()[5]
    assert np.allclose(R0, np.eye(3)) and np.allclose(t0, result.turntable.centre) and np.allclose(t5, t0)
    x = result.points[points[views == 5]] @ R5.T + t5
    px = result.params[0][0] * x[:, :2] / x[:, 2:] + result.params[0][1:]
    assert np.median(np.linalg.norm(px - uv[views == 5], axis=1)) < 0.45


def test_points_behind_a_camera_at_the_start_are_left_out() -> None:
    truth, Y, params, views, points, uv = _scene(2)
    R = list(truth.rotations())
    t = [truth.centre - r @ truth.centre for r in R]
    start = fit_turntable(R, t)
    first = points[views == 0][0]
    moved = Y.copy()
    moved[first] = [0.0, 0.0, -5.0]  # behind the reference camera, seen by others too: brought back
    # and one more point behind it, seen by the reference view alone: left out, it stays there
    moved = np.vstack([moved, [0.0, 0.0, -5.0]])
    views, points, uv = np.append(views, 0), np.append(points, len(Y)), np.vstack([uv, [320.0, 240.0]])
    result = adjust_turntable("SIMPLE_PINHOLE", [params], np.zeros(len(R), dtype=np.int64), views, points, uv,
                              moved, start)
    assert np.isinf(result.errors[-1]) and np.isfinite(result.errors[:-1]).all()
    assert np.median(result.errors[:-1]) < 0.45
    assert np.linalg.norm(result.points[first] + result.turntable.centre - Y[first]) < 0.05
