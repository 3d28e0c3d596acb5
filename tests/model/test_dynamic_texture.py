"""Dynamic texture fit: exact low-rank recovery, ordered eigenvalues, chunked Gram, half-res chroma, missing
texels (mean fill vs EM), quantization bounds, storage size and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.colour import YUV_TO_RGB, rgb_to_yuv
from strata.core.errors import InputError
from strata.model.dynamic_texture import (
    DynamicTextureConfig,
    fit_dynamic_texture,
    gram_matrix,
    quantization_error,
    quantize_basis,
    quantized,
    upsample_bilinear,
)


def low_rank_stack(m: int, h: int, w: int, rank: int, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """m linear-RGB images = mean + Σ_r a_jr P_r (+ noise): every YUV channel has centred rank ≤ ``rank``."""
    rng = np.random.default_rng(seed)
    mean = rng.uniform(0.2, 0.6, size=(h, w, 3))
    patterns = rng.normal(size=(rank, h, w, 3)) * 0.1
    coeffs = rng.normal(size=(m, rank))
    stack = mean + np.tensordot(coeffs, patterns, axes=1)
    stack += noise * rng.normal(size=stack.shape)
    return stack.astype(np.float32)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))


def test_rank_three_stack_is_recovered_exactly():
    stack = low_rank_stack(12, 16, 21, 3)
    dt = fit_dynamic_texture(stack.__getitem__, len(stack), DynamicTextureConfig(basis=(3, 3, 3), factor=(1, 1, 1)))
    assert [len(ch.basis) for ch in dt.channels] == [3, 3, 3]
    err = max(rms(dt.reconstruct_training(j) - stack[j]) for j in range(len(stack)))
    assert err < 1e-5
    # asking for more basis images than the data has variance drops the empty directions
    dt5 = fit_dynamic_texture(stack.__getitem__, len(stack), DynamicTextureConfig(basis=(5, 5, 5), factor=(1, 1, 1)))
    assert [len(ch.basis) for ch in dt5.channels] == [3, 3, 3]


def test_eigenvalues_descend_and_match_the_svd_and_the_basis_is_orthonormal():
    stack = low_rank_stack(10, 12, 12, 6, noise=0.01, seed=1)
    dt = fit_dynamic_texture(stack.__getitem__, len(stack),
                             DynamicTextureConfig(basis=(5, 2, 2), factor=(1, 1, 1), chunk_texels=50))
    y = rgb_to_yuv(stack)[..., 0].reshape(len(stack), -1).astype(np.float64)
    sv = np.linalg.svd(y - y.mean(axis=0), compute_uv=False)
    ch = dt.channels[0]
    assert np.all(np.diff(ch.eigenvalues) <= 0)
    assert np.allclose(ch.eigenvalues, sv[:5] ** 2, rtol=1e-4)
    b = ch.basis.reshape(5, -1).astype(np.float64)
    assert np.allclose(b @ b.T, np.eye(5), atol=1e-4)
    # training coefficients are the projections Bᵀ(t_j − t̄)
    proj = (y - ch.mean.ravel()) @ b.T
    assert np.allclose(ch.coefficients, proj, atol=1e-4)


def test_chunked_gram_equals_the_unchunked_one():
    a = np.random.default_rng(2).normal(size=(9, 1003)).astype(np.float32)
    full = a.astype(np.float64) @ a.T.astype(np.float64)
    for chunk in (1, 7, 128, 5000):
        assert np.allclose(gram_matrix(a, chunk), full, rtol=1e-5, atol=1e-4)


def test_half_resolution_chroma():
    h, w, m = 17, 22, 6  # odd height: the last block row is a partial block
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    images = []
    for _ in range(m):
        a, b, c = rng.uniform(-0.01, 0.01, size=3)
        yuv = np.stack([0.4 + 0.1 * rng.normal(size=(h, w)), a * xx + b * yy, c * (xx - yy)], axis=-1)
        images.append((yuv @ YUV_TO_RGB.T).astype(np.float32))
    stack = np.stack(images)
    full = fit_dynamic_texture(stack.__getitem__, m, DynamicTextureConfig(basis=(5, 2, 2), factor=(1, 1, 1)))
    half = fit_dynamic_texture(stack.__getitem__, m, DynamicTextureConfig(basis=(5, 2, 2), factor=(1, 2, 2)))
    assert half.channels[0].shape == (h, w)
    assert half.channels[1].shape == half.channels[2].shape == (9, 11)
    assert half.nbytes("int8") < full.nbytes("int8")
    # box averages of a linear chroma field, upsampled bilinearly, give the field back away from the borders
    for j in range(m):
        rec = rgb_to_yuv(half.reconstruct_training(j))
        truth = rgb_to_yuv(stack[j])
        assert np.max(np.abs(rec[1:-2, 1:-1, 1:] - truth[1:-2, 1:-1, 1:])) < 1e-5
        assert np.max(np.abs(rec[..., 0] - truth[..., 0])) < 1e-5  # full-res luma is exact (rank 5 = m − 1)


def test_upsampling_keeps_constants_and_the_size():
    up = upsample_bilinear(np.full((3, 4), 0.25, np.float32), 2, (5, 8))
    assert up.shape == (5, 8) and np.allclose(up, 0.25)


def test_mean_fill_is_the_per_texel_mean_of_valid_images():
    stack = low_rank_stack(8, 10, 10, 2, seed=4)
    masks = np.random.default_rng(4).uniform(size=stack.shape[:3]) > 0.3
    dt = fit_dynamic_texture(stack.__getitem__, 8, DynamicTextureConfig(basis=(0, 0, 0), factor=(1, 1, 1)), masks)
    yuv = rgb_to_yuv(stack)
    expect = (yuv * masks[..., None]).sum(axis=0) / np.maximum(masks.sum(axis=0), 1)[..., None]
    expect[masks.sum(axis=0) == 0] = 0.0
    for c in range(3):
        assert np.allclose(dt.channels[c].mean, expect[..., c], atol=1e-6)


def hidden_rms(missing: str) -> tuple[float, int]:
    """RMS error at the hidden texels of a rank-3 stack with 30 % missing texels, and the EM rounds run."""
    m, h, w = 40, 24, 24
    truth = low_rank_stack(m, h, w, 3, seed=5)
    noisy = truth + 0.002 * np.random.default_rng(6).normal(size=truth.shape).astype(np.float32)
    masks = np.random.default_rng(7).uniform(size=(m, h, w)) >= 0.3
    config = DynamicTextureConfig(basis=(3, 3, 3), factor=(1, 1, 1), missing=missing, em_iterations=200,
                                  em_tolerance=1e-4)
    dt = fit_dynamic_texture(noisy.__getitem__, m, config, masks)
    err = np.concatenate([(dt.reconstruct_training(j) - truth[j])[~masks[j]] for j in range(m)])
    return rms(err), dt.channels[0].em_rounds


def test_em_reconstructs_hidden_texels_better_than_mean_fill():
    mean_err, mean_rounds = hidden_rms("mean")
    em_err, em_rounds = hidden_rms("em")
    print(f"hidden-texel RMS (linear RGB): mean fill {mean_err:.5f}, EM {em_err:.5f} after {em_rounds} rounds")
    assert mean_rounds == 0 and 1 <= em_rounds <= 200
    assert em_err < 0.25 * mean_err
    assert em_err < 0.01


def test_int8_quantization_error_is_within_half_a_step():
    stack = low_rank_stack(10, 14, 18, 4, noise=0.01, seed=8)
    dt = fit_dynamic_texture(stack.__getitem__, 10, DynamicTextureConfig(basis=(4, 2, 2)))
    for ch in dt.channels:
        q = quantize_basis(ch.basis)
        assert q.data.dtype == np.int8 and np.abs(q.data.astype(int)).max() <= 127
        err = np.abs(q.unpack() - ch.basis)
        assert np.all(err <= q.scale[:, None, None] / 2 + 1e-7)
    errors = quantization_error(dt)
    assert 0 < errors["float16"] < errors["int8"]
    # bound: per channel |Σ y_i e_i| ≤ Σ |y_i| scale_i / 2, then the YUV → RGB matrix's row sums
    worst = [max(float(np.abs(ch.coefficients[j]) @ quantize_basis(ch.basis).scale) / 2 for j in range(10))
             for ch in dt.channels]
    assert errors["int8"] <= np.abs(YUV_TO_RGB).sum(axis=1).max() * max(worst)
    lossy = quantized(dt, "int8")
    assert rms(lossy.reconstruct_training(0) - dt.reconstruct_training(0)) > 0


def test_nbytes_counts_what_is_stored():
    stack = low_rank_stack(6, 8, 10, 3, seed=9)
    dt = fit_dynamic_texture(stack.__getitem__, 6, DynamicTextureConfig(basis=(3, 1, 1), factor=(1, 2, 2)))
    y_texels, c_texels = 80, 20
    mean = 4 * (y_texels + 2 * c_texels)
    coeffs = 4 * 6 * (3 + 1 + 1)
    assert dt.nbytes("float32") == mean + coeffs + 4 * (3 * y_texels + 2 * c_texels)
    assert dt.nbytes("float16") == mean + coeffs + 2 * (3 * y_texels + 2 * c_texels)
    assert dt.nbytes("int8") == mean + coeffs + (3 * y_texels + 2 * c_texels) + 8 * 5


def test_bad_input_names_the_image_and_the_field():
    good = low_rank_stack(4, 6, 6, 2)
    images = [good[0], good[1], np.zeros((6, 7, 3), np.float32)]
    with pytest.raises(InputError) as e:
        fit_dynamic_texture(images.__getitem__, 3)
    assert e.value.source == "image 2" and e.value.field == "shape"
    bad = good.copy()
    bad[1, 2, 3, 0] = np.nan
    with pytest.raises(InputError) as e:
        fit_dynamic_texture(bad.__getitem__, 4)
    assert e.value.source == "image 1" and e.value.field == "pixels"
    # a non-finite texel that the mask marks invalid is simply missing
    masks = np.ones((4, 6, 6), bool)
    masks[1, 2, 3] = False
    dt = fit_dynamic_texture(bad.__getitem__, 4, DynamicTextureConfig(basis=(1, 1, 1)), masks)
    assert all(np.isfinite(ch.basis).all() for ch in dt.channels)
    with pytest.raises(InputError) as e:
        fit_dynamic_texture(good.__getitem__, 4, masks=[np.ones((6, 6), bool)] * 3 + [np.ones((5, 6), bool)])
    assert e.value.source == "mask 3" and e.value.field == "shape"
    with pytest.raises(InputError):
        DynamicTextureConfig(missing="median")


def _weighted_error(dt, stack: np.ndarray, weights: np.ndarray) -> float:
    y = rgb_to_yuv(stack)[..., 0]
    rec = np.stack([rgb_to_yuv(dt.reconstruct_training(j))[..., 0] for j in range(len(stack))])
    return float((weights * (rec - y) ** 2).sum())


def test_camera_space_weights_give_the_weighted_best_rank_k_fit():
    # Σ_t w_t ‖x_t − B_t y‖² is least for the weighted fit (its optimum is the SVD of X diag(√w)), and the unweighted
    # error least for the unweighted fit: each is the optimum of its own norm, so both orders must hold
    stack = low_rank_stack(14, 12, 15, 8, noise=0.02, seed=3)
    weights = np.random.default_rng(4).uniform(0.0, 1.0, (12, 15)) ** 4 * 50  # strongly uneven coverage
    config = DynamicTextureConfig(basis=(3, 0, 0), factor=(1, 1, 1), chunk_texels=37)
    plain = fit_dynamic_texture(stack.__getitem__, len(stack), config)
    camera = fit_dynamic_texture(stack.__getitem__, len(stack), config, texel_weights=weights)
    assert _weighted_error(camera, stack, weights) < _weighted_error(plain, stack, weights)  # measured 370 < 404
    assert _weighted_error(plain, stack, np.ones_like(weights)) < _weighted_error(camera, stack, np.ones_like(weights))
    # and it is that optimum: the projection of X onto the leading left singular vectors of X diag(√w)
    y = rgb_to_yuv(stack)[..., 0].reshape(len(stack), -1).astype(np.float64)
    x = y - y.mean(axis=0)
    u = np.linalg.svd(x * np.sqrt(weights.ravel()), full_matrices=False)[0][:, :3]
    rec = np.stack([rgb_to_yuv(camera.reconstruct_training(j))[..., 0].ravel() for j in range(len(stack))])
    np.testing.assert_allclose(rec - y.mean(axis=0), u @ u.T @ x, atol=1e-4)


def test_bad_texel_weights_are_refused():
    stack = low_rank_stack(4, 6, 7, 2)
    for weights in (np.ones((6, 6)), np.full((6, 7), -1.0), np.full((6, 7), np.nan)):
        with pytest.raises(InputError, match="texel weights"):
            fit_dynamic_texture(stack.__getitem__, len(stack), texel_weights=weights)


def _yuv_stack(m: int, chroma: float, seed: int = 5) -> np.ndarray:
    """m images (linear RGB) whose luma varies along 4 patterns by 0.1 and whose U and V each vary along 3 by
    ``chroma`` across them."""
    rng = np.random.default_rng(seed)
    h, w = 16, 18
    yuv = np.empty((m, h, w, 3))
    for c, (level, size, rank) in enumerate(((0.4, 0.1, 4), (0.02, chroma, 3), (0.02, chroma, 3))):
        yuv[..., c] = level + size * np.tensordot(rng.normal(size=(m, rank)), rng.normal(size=(rank, h, w)), axes=1)
    return (yuv @ YUV_TO_RGB.T).astype(np.float32)


@pytest.mark.parametrize("factor", [1, 2])
@pytest.mark.parametrize("weighted", [False, True])
def test_chroma_that_hardly_varies_gets_no_basis_images_under_the_floor(factor, weighted):
    weights = np.random.default_rng(6).uniform(0.5, 2.0, (16, 18)) if weighted else None
    for chroma, kept in ((0.01, False), (0.03, True)):  # (0.01 / 0.1)² = 1 % and 9 % of the luma's variation
        stack = _yuv_stack(10, chroma)
        floored = fit_dynamic_texture(stack.__getitem__, len(stack), DynamicTextureConfig(
            basis=(4, 3, 3), factor=(1, factor, factor), chroma_floor=0.03), texel_weights=weights)
        plain = fit_dynamic_texture(stack.__getitem__, len(stack), DynamicTextureConfig(
            basis=(4, 3, 3), factor=(1, factor, factor)), texel_weights=weights)
        counts = [len(ch.basis) for ch in floored.channels]
        assert counts == ([4, 3, 3] if kept else [4, 0, 0]), (chroma, counts)
        assert [len(ch.basis) for ch in plain.channels] == [4, 3, 3]
        for a, b in zip(floored.channels, plain.channels, strict=True):  # the means and the luma are the same fit
            np.testing.assert_array_equal(a.mean, b.mean)
        np.testing.assert_array_equal(floored.channels[0].basis, plain.channels[0].basis)


def test_the_chroma_floor_must_be_a_fraction():
    for floor in (-0.1, 1.0, float("nan")):
        with pytest.raises(InputError, match="chroma_floor"):
            DynamicTextureConfig(chroma_floor=floor)
