"""PTM and hemispherical-harmonics relighting baselines on synthetic texels with known reflectance."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.errors import InputError
from strata.model import reflectance_fit as rf

H = W = 16


def upper_lights(n: int, max_degrees: float, rng: np.random.Generator) -> np.ndarray:
    z = rng.uniform(np.cos(np.radians(max_degrees)), 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    s = np.sqrt(1 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def lambertian_scene(seed: int = 1):
    """Normals tilted up to 40°, lights up to 75° from the camera axis (so some texels are in attached shadow)."""
    rng = np.random.default_rng(seed)
    tilt, az = np.radians(rng.uniform(0, 40, (H, W))), rng.uniform(0, 2 * np.pi, (H, W))
    normals = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=-1)
    albedo = rng.uniform(0.2, 0.9, (H, W, 3))

    def render(lights: np.ndarray) -> np.ndarray:
        shade = np.maximum(np.einsum("hwc,mc->mhw", normals, lights), 0.0)
        return (albedo * shade[..., None]).astype(np.float32)

    train, held = upper_lights(40, 75, rng), upper_lights(20, 75, rng)
    return train, render(train), held, render(held)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


def test_hsh_basis_is_orthonormal_on_the_hemisphere():
    x, wx = np.polynomial.legendre.leggauss(12)
    z, wz = (x + 1) / 2, wx / 2                      # cos θ on [0, 1]
    phi = np.arange(32) * (2 * np.pi / 32)           # exact for trigonometric degree < 32
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1 - zz * zz)
    dirs = np.stack([s * np.cos(pp), s * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    w = np.outer(wz, np.full(32, 2 * np.pi / 32)).ravel()
    b = rf.hsh_basis(dirs, 4)
    assert b.shape == (len(dirs), 16)
    np.testing.assert_allclose(b.T @ (w[:, None] * b), np.eye(16), atol=1e-10)


def test_ptm_recovers_biquadratic_data_exactly():
    rng = np.random.default_rng(2)
    coeffs = rng.normal(size=(H, W, 3, 6))
    lights = upper_lights(12, 70, rng)
    images = np.einsum("mn,hwcn->mhwc", rf.ptm_basis(lights), coeffs).astype(np.float32)
    model = rf.fit_ptm(images, lights)
    np.testing.assert_allclose(model.coeffs, coeffs, atol=2e-5)
    held = upper_lights(5, 70, rng)
    np.testing.assert_allclose(rf.evaluate_ptm(model, held),
                               np.einsum("mn,hwcn->mhwc", rf.ptm_basis(held), coeffs), atol=2e-5)
    np.testing.assert_allclose(rf.evaluate_ptm(model, held[0]), rf.evaluate_ptm(model, held)[0])


def test_lrgb_ptm_recovers_a_biquadratic_luminance_times_colour():
    rng = np.random.default_rng(3)
    lum = rng.uniform(0.1, 1.0, (H, W, 6))
    colour = rng.uniform(0.0, 1.0, (H, W, 3))
    lights = upper_lights(10, 70, rng)
    images = (np.einsum("mn,hwn->mhw", rf.ptm_basis(lights), lum)[..., None] * colour).astype(np.float32)
    model = rf.fit_lrgb_ptm(images, lights)
    held = upper_lights(5, 70, rng)
    truth = np.einsum("mn,hwn->mhw", rf.ptm_basis(held), lum)[..., None] * colour
    np.testing.assert_allclose(rf.evaluate_lrgb_ptm(model, held), truth, atol=1e-4)


def test_lambertian_texture_ptm_fits_training_and_hsh3_beats_hsh2_on_held_out_lights():
    train, images, held, truth = lambertian_scene()
    ptm, lrgb = rf.fit_ptm(images, train), rf.fit_lrgb_ptm(images, train)
    hsh2, hsh3 = rf.fit_hsh(images, train, 2), rf.fit_hsh(images, train, 3)
    # Measured RMS (images' own RMS 0.40): PTM train 0.0174, held 0.0195; HSH2 held 0.0142; HSH3 held 0.0101.
    assert rms(rf.evaluate_ptm(ptm, train), images) < 0.025
    assert rms(rf.evaluate_ptm(ptm, held), truth) < 0.03
    # Lambertian colour is a per-texel scale of the shading, so LRGB loses nothing here.
    np.testing.assert_allclose(rf.evaluate_lrgb_ptm(lrgb, held), rf.evaluate_ptm(ptm, held), atol=1e-4)
    e2, e3 = rms(rf.evaluate_hsh(hsh2, held), truth), rms(rf.evaluate_hsh(hsh3, held), truth)
    assert e3 < 0.8 * e2


def test_nbytes_counts_8_bit_planes_with_scale_and_bias():
    train, images, _, _ = lambertian_scene()
    assert rf.fit_ptm(images, train).nbytes == 18 * (H * W + 8)
    assert rf.fit_lrgb_ptm(images, train).nbytes == 9 * (H * W + 8)
    assert rf.fit_hsh(images, train, 2).nbytes == 12 * (H * W + 8)
    assert rf.fit_hsh(images, train, 3).nbytes == 27 * (H * W + 8)


def test_bad_lights_raise_input_error_naming_the_light():
    train, images, _, _ = lambertian_scene()
    with pytest.raises(InputError, match="count"):
        rf.fit_ptm(images[:5], train[:5])
    with pytest.raises(InputError, match="count"):
        rf.fit_hsh(images[:8], train[:8], 3)
    with pytest.raises(InputError, match="count"):
        rf.fit_ptm(images, train[:-1])
    below = train.copy()
    below[7] = [0.6, 0.0, -0.8]
    with pytest.raises(InputError, match="light 7") as err:
        rf.fit_ptm(images, below)
    assert err.value.source == "lights" and "horizon" in err.value.message
    grazing = train.copy()
    grazing[4] = [0.995, 0.0, -0.0999]  # on a dome's lowest ring, just below the horizon: kept (issue 13)
    assert np.isfinite(rf.fit_hsh(images, grazing / np.linalg.norm(grazing, axis=1, keepdims=True), 2).coeffs).all()
    longer = train.copy()
    longer[11] *= 2.0
    with pytest.raises(InputError, match="light 11") as err:
        rf.fit_lrgb_ptm(images, longer)
    assert "unit" in err.value.message
    with pytest.raises(InputError, match="shape"):
        rf.fit_ptm(images[..., :2], train)
    # One ring of lights at a single elevation: l_u² + l_v² is constant, so the PTM terms are dependent.
    phi = np.arange(12) * (np.pi / 6)
    ring = np.stack([np.cos(phi), np.sin(phi), np.ones(12)], axis=1) / np.sqrt(2)
    with pytest.raises(InputError, match="degenerate"):
        rf.fit_ptm(images[:12], ring)
    with pytest.raises(InputError, match="light 0"):
        rf.evaluate_ptm(rf.fit_ptm(images, train), np.array([0.0, 0.0, -1.0]))
