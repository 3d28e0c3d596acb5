"""Height from normals (issue 15): Frankot–Chellappa and the masked least-squares solve on known height fields."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.errors import InputError
from strata.model import normal_integration as ni


def height_field(h: int = 96, w: int = 112) -> np.ndarray:
    """A smooth, non-periodic relief (pixel units): a bump, a slope and a wave."""
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    bump = 12.0 * np.exp(-((c - 0.4 * w) ** 2 + (r - 0.55 * h) ** 2) / (2 * (w / 8) ** 2))
    return bump + 0.05 * c - 0.03 * r + 3.0 * np.sin(c / w * 7) * np.cos(r / h * 5)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


def notched_disc(h: int, w: int) -> np.ndarray:
    r, c = np.mgrid[0:h, 0:w]
    mask = (c - w / 2) ** 2 + (r - h / 2) ** 2 < (0.42 * min(h, w)) ** 2
    return mask & ~((np.abs(c - w / 2) < w / 10) & (r < h / 2))  # a slot cut in from the top


@pytest.mark.filterwarnings("error")  # e.g. SuperLU's MatrixRankWarning: every part must be pinned
@pytest.mark.parametrize("method", ["frankot_chellappa", "poisson", "auto"])
def test_recovers_a_known_height_on_the_rectangle(method):
    height = height_field()
    z = ni.integrate_normals(ni.height_to_normals(height), method=method)
    assert z.dtype == np.float32 and z.shape == height.shape
    assert abs(float(z.mean())) < 1e-4
    # measured: RMS 0.0040 pixels (both solvers) of a 15-pixel range
    assert rms(z, height - height.mean()) < 1e-3 * np.ptp(height)


def test_frankot_chellappa_is_the_least_squares_solution_on_the_rectangle():
    n = ni.height_to_normals(height_field(50, 70))
    rng = np.random.default_rng(2)
    n = n + 0.05 * rng.standard_normal(n.shape)  # not integrable: both must find the same least-squares h
    n[..., 2] = np.abs(n[..., 2])
    np.testing.assert_allclose(ni.frankot_chellappa(n), ni.poisson_integrate(n), atol=2e-5)


def test_recovers_a_known_height_inside_a_non_rectangular_mask():
    height = height_field()
    mask = notched_disc(*height.shape)
    assert 0.3 < mask.mean() < 0.6
    z = ni.integrate_normals(ni.height_to_normals(height), mask)  # auto: the least-squares solve
    truth = height - height[mask].mean()
    assert rms(z[mask], truth[mask]) < 2e-3 * np.ptp(height[mask])  # measured: 0.0056 of 14.2 pixels
    assert abs(float(z[mask].mean())) < 1e-5
    assert (z[~mask] == 0).all()
    # what is outside the mask does not matter
    noisy = ni.height_to_normals(height)
    noisy[~mask] = [1.0, 0.0, 0.0]
    noisy[0, 0] = np.nan
    np.testing.assert_allclose(ni.poisson_integrate(noisy, mask), z, atol=1e-5)


@pytest.mark.filterwarnings("error")
def test_each_connected_part_has_zero_mean():
    height = height_field(40, 60)
    mask = np.zeros(height.shape, bool)
    mask[5:30, 3:25] = True
    mask[10:35, 35:55] = True
    mask[38, 58] = True  # a lone pixel
    z = ni.poisson_integrate(ni.height_to_normals(height), mask)
    for part in (np.s_[5:30, 3:25], np.s_[10:35, 35:55]):
        assert abs(float(z[part].mean())) < 1e-5
        truth = height[part] - height[part].mean()
        assert rms(z[part], truth) < 2e-3 * np.ptp(height)
    assert z[38, 58] == 0


def test_signs_follow_the_surface_frame():
    """x right = columns, y up = rows decreasing: a normal leaning left and down (n_x, n_y < 0) is a surface
    rising to the right and toward the top of the image."""
    h, w = 20, 30
    n = np.zeros((h, w, 3))
    n[...] = [-0.2, -0.1, 1.0]
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    for method in ("frankot_chellappa", "poisson"):
        z = ni.integrate_normals(n, method=method)
        np.testing.assert_allclose(np.diff(z, axis=1), 0.2, atol=1e-3)  # ∂h/∂column = −n_x / n_z
        np.testing.assert_allclose(np.diff(z, axis=0), -0.1, atol=1e-3)  # ∂h/∂row = +n_y / n_z
    p, q = ni.gradients(n)
    np.testing.assert_allclose(p, 0.2)
    np.testing.assert_allclose(q, -0.1)
    back = ni.height_to_normals(ni.integrate_normals(n))
    np.testing.assert_allclose(back, n, atol=1e-5)


def test_grazing_normals_are_clamped():
    n = np.zeros((16, 16, 3))
    n[..., 2] = 1.0
    n[8, 8] = [1.0, 0.0, 0.0]  # n_z = 0
    n[3, 4] = [0.0, 0.6, -0.8]  # facing away
    for method in ("frankot_chellappa", "poisson"):
        z = ni.integrate_normals(n, method=method)
        assert np.isfinite(z).all()
        assert np.abs(z).max() < 1.0 / ni.MIN_NZ


@pytest.mark.parametrize(("call", "field"), [
    (lambda n: ni.integrate_normals(n[..., :2]), "shape"),
    (lambda n: ni.integrate_normals(n, np.ones((3, 3), bool)), "shape"),
    (lambda n: ni.integrate_normals(n, np.zeros(n.shape[:2], bool)), "values"),
    (lambda n: ni.integrate_normals(np.where(np.arange(3) == 0, np.nan, n)), "values"),
    (lambda n: ni.integrate_normals(n, method="fft"), "method"),
    (lambda n: ni.integrate_normals(n, np.eye(*n.shape[:2], dtype=bool), method="frankot_chellappa"), "method"),
    (lambda n: ni.integrate_normals(n, min_nz=0.0), "min_nz"),
    (lambda n: ni.height_to_normals(np.zeros(5)), "shape"),
])
def test_bad_inputs_raise(call, field):
    n = ni.height_to_normals(height_field(12, 14)).astype(np.float64)
    with pytest.raises(InputError) as info:
        call(n)
    assert info.value.field == field
