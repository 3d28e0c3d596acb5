"""Cubic RBF over directions and its octahedral table: interpolation, accuracy against baselines, wrapping."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.errors import InputError
from strata.model import direction_lut as dl
from strata.model import octahedral as octa


def random_directions(n: int, domain: str, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if domain == "hemisphere":
        d[:, 2] = np.abs(d[:, 2])
    return d


def smooth(d: np.ndarray) -> np.ndarray:
    """Two channels: a quadratic spherical polynomial and a smooth non-polynomial function of direction."""
    x, y, z = d.T
    return np.stack([0.3 + x * y + 0.5 * z * z - 0.4 * x + y * z, np.cos(2 * x) + y * y * z], axis=1)


def fitted(n: int, domain: str, seed: int) -> dl.DirectionRBF:
    d = random_directions(n, domain, seed)
    return dl.fit(d, smooth(d))


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def test_rbf_passes_through_the_samples_and_reproduces_linear_functions():
    d = random_directions(40, "sphere", 0)
    linear = 0.5 + d @ np.array([0.3, -1.0, 2.0])
    rbf = dl.fit(d, np.column_stack([smooth(d), linear]))
    np.testing.assert_allclose(dl.direct(rbf, d)[:, :2], smooth(d), atol=1e-9)
    q = random_directions(500, "sphere", 1)
    np.testing.assert_allclose(dl.direct(rbf, q)[:, 2], 0.5 + q @ np.array([0.3, -1.0, 2.0]), atol=1e-9)
    np.testing.assert_allclose(dl.nearest_sample(rbf, d), rbf.values)


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_lut_is_close_to_direct_and_both_beat_nearest_sample(domain):
    d, q = random_directions(60, domain, 2), random_directions(3000, domain, 3)
    rbf = dl.fit(d, smooth(d))
    lut = dl.build_lut(rbf, 64, domain)
    assert lut.table.shape == (64, 64, 2) and lut.table.dtype == np.float32
    e_direct, e_lut, e_nearest = (rms(f, smooth(q)) for f in (dl.direct(rbf, q), dl.lookup(lut, q),
                                                             dl.nearest_sample(rbf, q)))
    # Measured (held-out RMS): sphere 0.0107 / 0.0109 / 0.216, hemisphere 0.0055 / 0.0057 / 0.153.
    assert e_direct < 0.1 * e_nearest
    assert e_lut < 1.1 * e_direct


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_lookup_at_texel_centres_returns_the_table(domain):
    rbf = fitted(30, domain, 4)
    lut = dl.build_lut(rbf, 8, domain)
    centres = octa.texel_directions(8, domain)
    np.testing.assert_allclose(dl.lookup(lut, centres.reshape(-1, 3)), lut.table.reshape(-1, 2), atol=1e-6)


def test_sphere_lookup_is_continuous_across_the_folded_border():
    rbf = fitted(50, "sphere", 5)
    lut = dl.build_lut(rbf, 16, "sphere")
    eps = 1e-7
    t = np.linspace(-0.95, 0.95, 7)
    near = np.full_like(t, 1 - eps)
    for a, b in [(np.stack([near, t], 1), np.stack([near, -t], 1)),         # right edge: (1, v) ~ (1, -v)
                 (np.stack([t, -near], 1), np.stack([-t, -near], 1)),       # bottom edge: (u, -1) ~ (-u, -1)
                 (np.array([[1 - eps, 1 - eps]]), np.array([[-1 + eps, -1 + eps]]))]:  # corners: the south pole
        np.testing.assert_allclose(dl.lookup(lut, octa.sphere_decode(a)), dl.lookup(lut, octa.sphere_decode(b)),
                                   atol=1e-5)


def test_hemisphere_lookup_clamps_at_the_horizon():
    rbf = fitted(50, "hemisphere", 6)
    lut = dl.build_lut(rbf, 16, "hemisphere")
    horizon = octa.hemisphere_decode(np.array([[1.0, 0.3], [-0.2, -1.0]]))
    assert np.all(np.isfinite(dl.lookup(lut, horizon)))
    np.testing.assert_allclose(dl.lookup(lut, horizon * [1, 1, -1]), dl.lookup(lut, horizon))


def test_bad_sample_directions_raise_input_error():
    d = random_directions(10, "sphere", 7)
    d[3] *= 1.1
    with pytest.raises(InputError, match="direction 3"):
        dl.fit(d, np.zeros(10))
    with pytest.raises(InputError, match="at least 3"):
        dl.fit(d[:2], np.zeros(2))
    with pytest.raises(InputError, match="shape"):
        dl.fit(random_directions(10, "sphere", 8), np.zeros((9, 2)))
    twice = random_directions(10, "sphere", 9)
    twice[7] = twice[2]
    with pytest.raises(InputError, match="coincide"):
        dl.fit(twice, np.zeros(10))


def test_a_ring_of_directions_at_one_elevation_interpolates():
    # a turntable ring: every direction has z = 0.5, so 1, x, y, z are dependent on the samples
    phi = np.linspace(0, 2 * np.pi, 14, endpoint=False)
    dirs = np.stack([np.sqrt(0.75) * np.cos(phi), np.sqrt(0.75) * np.sin(phi), np.full(14, 0.5)], axis=1)
    values = np.stack([np.cos(phi), np.sin(2 * phi)], axis=1)
    rbf = dl.fit(dirs, values)
    np.testing.assert_allclose(dl.direct(rbf, dirs), values, atol=1e-8)
    between = np.stack([np.sqrt(0.75) * np.cos(phi + 0.22), np.sqrt(0.75) * np.sin(phi + 0.22), np.full(14, 0.5)], 1)
    assert np.abs(dl.direct(rbf, between)).max() < 1.5  # no blow-up between the samples
    table = dl.build_lut(rbf, 32, "sphere").table
    assert np.isfinite(table).all() and np.abs(table).max() < 20


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_least_squares_bake_recovers_a_table_that_bilinear_lookups_reproduce(domain):
    # f is itself the bilinear look-up of a table T0 (wrapped on the sphere, clamped on the hemisphere): it lies
    # in the span the bake projects onto, so the least-squares table is T0, while point samples are T0 too only
    # at the centres -- the projection must not move what it can represent exactly
    t0 = dl.DirectionLUT(np.random.default_rng(5).normal(size=(12, 12, 3)).astype(np.float32), domain)
    lut = dl.build_lut(lambda d: dl.lookup(t0, d), 12, domain, bake="least-squares")
    np.testing.assert_allclose(lut.table, t0.table, atol=1e-4)


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_least_squares_bake_is_nearer_a_smooth_function_than_point_samples(domain):
    q = random_directions(4000, domain, 6)
    errors = {bake: rms(dl.lookup(dl.build_lut(smooth, 8, domain, bake=bake), q), smooth(q)) for bake in dl.BAKES}
    # Measured (RMS at R = 8 over directions uniform on the domain): sphere 0.0618 → 0.0382, hemisphere
    # 0.0442 → 0.0311.
    assert errors["least-squares"] < 0.8 * errors["samples"]


def test_an_unknown_bake_is_refused():
    with pytest.raises(InputError, match="bake"):
        dl.build_lut(smooth, 8, "sphere", bake="cubic")
