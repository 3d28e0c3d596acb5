"""Octahedral maps: exact round trips, the sphere map's wrapped border, and bounded area distortion."""

from __future__ import annotations

import numpy as np
import pytest

from strata.model import octahedral as octa


def random_directions(n: int, domain: str, seed: int = 0) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if domain == "hemisphere":
        d[:, 2] = np.abs(d[:, 2])
    return d


AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_direction_round_trip_is_exact(domain):
    d = random_directions(10000, domain)
    d = np.vstack([d, AXES if domain == "sphere" else AXES[AXES[:, 2] >= 0]])
    uv = octa.encode(d, domain)
    assert np.all(np.abs(uv) <= 1.0)
    np.testing.assert_allclose(octa.decode(uv, domain), d, atol=1e-12)


@pytest.mark.parametrize("domain", octa.DOMAINS)
def test_square_round_trip_and_unit_output(domain):
    uv = np.random.default_rng(1).uniform(-1, 1, size=(10000, 2))
    d = octa.decode(uv, domain)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(octa.encode(d, domain), uv, atol=1e-12)
    if domain == "hemisphere":
        assert np.all(d[:, 2] >= 0.0)


def test_sphere_upper_half_fills_the_diamond_and_lower_half_the_corners():
    d = random_directions(5000, "sphere")
    l1 = np.abs(octa.sphere_encode(d)).sum(axis=1)
    assert np.all(l1[d[:, 2] > 0] <= 1.0 + 1e-12) and np.all(l1[d[:, 2] < 0] >= 1.0 - 1e-12)


def test_sphere_border_is_mirrored_and_corners_are_the_south_pole():
    t = np.linspace(-1, 1, 9)
    one = np.ones_like(t)
    for sign in (1.0, -1.0):
        right, right_mirror = np.stack([sign * one, t], 1), np.stack([sign * one, -t], 1)
        top, top_mirror = np.stack([t, sign * one], 1), np.stack([-t, sign * one], 1)
        np.testing.assert_allclose(octa.sphere_decode(right), octa.sphere_decode(right_mirror), atol=1e-15)
        np.testing.assert_allclose(octa.sphere_decode(top), octa.sphere_decode(top_mirror), atol=1e-15)
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
    np.testing.assert_allclose(octa.sphere_decode(corners), [[0, 0, -1]] * 4, atol=1e-15)


def test_hemisphere_border_is_the_horizon():
    t = np.linspace(-1, 1, 11)
    border = np.vstack([np.stack([t, np.ones_like(t)], 1), np.stack([-np.ones_like(t), t], 1)])
    assert np.all(np.abs(octa.hemisphere_decode(border)[:, 2]) < 1e-15)
    below = np.array([[0.6, 0.0, -0.8]])
    np.testing.assert_allclose(octa.hemisphere_decode(octa.hemisphere_encode(below)), [[1.0, 0.0, 0.0]], atol=1e-15)


@pytest.mark.parametrize(("domain", "total"), [("sphere", 4 * np.pi), ("hemisphere", 2 * np.pi)])
def test_texel_solid_angles_are_exact_and_distortion_is_bounded(domain, total):
    omega = octa.texel_solid_angles(64, domain)
    assert omega.sum() == pytest.approx(total, rel=1e-12)
    # Exact, not a quadrature: four texels of the 128² table make up one of the 64² table.
    fine = octa.texel_solid_angles(128, domain).reshape(64, 2, 64, 2).sum(axis=(1, 3))
    np.testing.assert_allclose(fine, omega, rtol=1e-9)
    # Measured max/min texel solid angle at 64²: 4.87 (sphere), 4.95 (hemisphere).
    assert omega.max() / omega.min() < 5.0


def test_texel_directions_are_the_decoded_centres():
    d = octa.texel_directions(4, "sphere")
    assert d.shape == (4, 4, 3)
    np.testing.assert_allclose(d[0, 0], octa.sphere_decode(np.array([-0.75, -0.75])))
    np.testing.assert_allclose(d[3, 0], octa.sphere_decode(np.array([0.75, -0.75])))
