"""Coefficient functions chosen by validation and the automatic basis of the relightable texture (issue 13)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures.lit_captures import relief_capture, write_lit_capture

from strata.capture.formats import load_capture
from strata.cli import main
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.eval.relight import psnr, to_surface_frame
from strata.exchange.model_file import read_model_glb
from strata.model import coefficient_fit as cf
from strata.model.direction_lut import build_lut, cubic_kernel, fit, lookup
from strata.model.dynamic_texture import DynamicTextureConfig, fit_dynamic_texture
from strata.model.relightable import choose_table, fit_relightable, fit_relightable_report
from strata.synthetic.light_stage import INFO_FILE, spiral_directions, write_light_stage_capture


def cap(n: int, seed: int = 0) -> np.ndarray:
    """n directions spread over the cap above 15° elevation (a dome of lights)."""
    return spiral_directions(n, 0, seed, (15.0, 90.0))[0]


def smooth(d: np.ndarray) -> np.ndarray:
    """Two smooth non-polynomial functions of the light direction."""
    x, y, z = d.T
    return np.stack([np.exp(1.5 * z) * np.cos(2 * x) + 0.5 * np.sin(3 * y), 0.4 + 0.6 * z + 0.3 * np.cos(4 * x * y)],
                    axis=1)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.mark.parametrize(("name", "smoothing"), [("rbf-loo", 0.0), ("rbf-loo", 1e-3), ("hybrid", 0.05),
                                                 ("ptm", np.inf), ("hsh3", np.inf)])
def test_closed_form_leave_one_out_equals_refitting(name, smoothing):
    d = cap(25, 1)
    y = smooth(d) + 0.05 * np.random.default_rng(2).normal(size=(25, 2))
    residuals = cf.loo_errors(d, y, name, smoothing)
    c = cf.candidate(name)
    lam = smoothing * cubic_kernel(d, d).mean() if np.isfinite(smoothing) else None
    for i in (0, 7, 24):
        keep = np.arange(25) != i
        p = cf.terms(c.terms, d[keep])
        if lam is None:  # the terms alone: least squares
            coef = np.linalg.lstsq(p, y[keep], rcond=None)[0]
            pred = cf.terms(c.terms, d[i:i + 1]) @ coef
        else:
            n, r = p.shape
            a = np.zeros((n + r, n + r))
            a[:n, :n] = cubic_kernel(d[keep], d[keep]) + lam * np.eye(n)
            a[:n, n:], a[n:, :n] = p, p.T
            sol = np.linalg.lstsq(a, np.vstack([y[keep], np.zeros((r, 2))]), rcond=None)[0]
            pred = cubic_kernel(d[i:i + 1], d[keep]) @ sol[:n] + cf.terms(c.terms, d[i:i + 1]) @ sol[n:]
        np.testing.assert_allclose(residuals[i], y[i] - pred[0], rtol=1e-6, atol=1e-8)


def test_validation_keeps_the_interpolant_when_samples_are_dense_and_exact():
    d, q = cap(160, 3), cap(400, 4)
    name, f, scores = cf.choose_function(d, smooth(d))
    rbf = cf.fit_function(d, smooth(d), "rbf")[0]
    assert name in ("rbf", "rbf-loo") and np.all(f.smoothing <= 1e-6)  # the interpolant (λ = 0 or next to it)
    assert rms(f(q), smooth(q)) <= 1.01 * rms(rbf(q), smooth(q))
    assert scores[name] > scores["ptm"] + 20 and scores[name] > scores["hsh3"] + 20


def gentle(d: np.ndarray) -> np.ndarray:
    """Two slowly varying functions of the light direction, like the leading coefficients of a matte object."""
    x, y, z = d.T
    return np.stack([0.5 + 0.8 * z + 0.3 * x * z, 0.2 + 0.4 * (x + y) * z + 0.2 * np.cos(2 * y)], axis=1)


def test_validation_smooths_when_samples_are_noisy():
    q, ratios = cap(400, 9), []
    for seed in range(6):
        d = cap(40, seed)
        y = gentle(d) + 0.1 * gentle(d).std(axis=0) * np.random.default_rng(seed + 10).normal(size=(40, 2))
        name, f, _ = cf.choose_function(d, y)
        rbf = cf.fit_function(d, y, "rbf")[0]
        assert name != "rbf" and np.all(f.smoothing > 0)  # not the interpolant of the noise
        assert rms(f(d), y) > 0.002  # it does not pass through the noisy samples
        ratios.append(rms(f(q), gentle(q)) / rms(rbf(q), gentle(q)))
    # measured: 0.56 … 0.87 of the interpolant's error against the truth, mean 0.72
    assert max(ratios) < 0.95 and np.mean(ratios) < 0.85


@pytest.mark.parametrize("name", ["rbf-loo", "rbf-gcv", "hybrid"])
def test_chosen_lambda_is_finite_and_positive_on_noisy_samples(name):
    d = cap(40, 5)
    y = smooth(d) + 0.1 * np.random.default_rng(6).normal(size=(40, 2))
    f, loo = cf.fit_function(d, y, name)
    assert np.all(np.isfinite(f.smoothing)) and np.all(f.smoothing > 0)
    assert np.all(np.isfinite(loo))
    # on exact samples the same choice drops to (almost) nothing
    assert cf.fit_function(d, smooth(d), "rbf-loo")[0].smoothing.max() < f.smoothing.min()


def test_held_out_pca_from_the_gram_matrix_matches_a_refit():
    rng = np.random.default_rng(7)
    stack = (rng.normal(size=(14, 6)) @ rng.normal(size=(6, 300)) + 0.01 * rng.normal(size=(14, 300)))
    stack -= stack.mean(axis=0)
    train, held = np.arange(14) % 5 != 2, np.arange(14) % 5 == 2
    coeffs, proj, norm2 = cf.held_out_pca(stack @ stack.T, np.flatnonzero(train), np.flatnonzero(held), 4)
    mean = stack[train].mean(axis=0)
    vt = np.linalg.svd(stack[train] - mean, full_matrices=False)[2]
    signs = np.sign(np.sum(coeffs * ((stack[train] - mean) @ vt[:4].T), axis=0))
    np.testing.assert_allclose(coeffs * signs, (stack[train] - mean) @ vt[:4].T, atol=1e-8)
    np.testing.assert_allclose(proj * signs, (stack[held] - mean) @ vt[:4].T, atol=1e-8)
    np.testing.assert_allclose(norm2, np.sum((stack[held] - mean) ** 2, axis=1), rtol=1e-10)


def _linear(photos):
    return np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)


def test_the_rbf_with_a_fixed_basis_is_the_old_model():
    photos, lights = relief_capture(count=12, size=20)
    linear, surface = _linear(photos), to_surface_frame(lights)
    config = DynamicTextureConfig(basis=(5, 2, 2))
    model = fit_relightable(linear, surface, config, coefficients="rbf")
    texture = fit_dynamic_texture(lambda i: linear[i], len(linear), config)
    for ours, old in zip(model.texture.channels, texture.channels, strict=True):
        np.testing.assert_allclose(ours.mean, old.mean, atol=1e-6)
        np.testing.assert_allclose(np.abs(ours.coefficients), np.abs(old.coefficients), rtol=1e-4, atol=1e-5)
    y = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    old = build_lut(fit(surface, y), 32, "hemisphere")
    # the same table wherever the interpolant stays within the clamp (training range ± half of it)
    lo, hi = y.min(axis=0), y.max(axis=0)
    inside = (old.table >= lo - 0.5 * (hi - lo)) & (old.table <= hi + 0.5 * (hi - lo))
    assert inside.mean() > 0.6
    np.testing.assert_allclose(model.lut.table[inside], old.table[inside], rtol=1e-4, atol=1e-5 * np.abs(y).max())


def test_the_report_names_the_choice_and_a_fixed_basis_is_kept():
    photos, lights = relief_capture(count=16, size=24)
    model, report = fit_relightable_report(_linear(photos), to_surface_frame(lights),
                                           DynamicTextureConfig(basis=(4, 2, 2)))
    assert report.basis == model.basis_counts == (4, 2, 2) and not report.auto_basis
    assert report.coefficients in cf.AUTO_CANDIDATES and report.validated
    assert set(report.loo_psnr) == set(cf.AUTO_CANDIDATES) and report.held_out == 16
    assert report.coefficients in report.summary() and "held-out" in report.summary()


@pytest.mark.parametrize("budget", [4.5, 9.0, 15.0])
def test_basis_auto_respects_the_budget(tmp_path, capsys, budget):
    photos, lights = relief_capture(count=16, size=64)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    out = tmp_path / "m.glb"
    assert main(["relight", "build", str(capture), "-o", str(out), "--budget", str(budget)]) == 0
    model = read_model_glb(out)
    assert model.nbytes() / (64 * 64) <= budget
    assert sum(model.basis_counts) >= 1
    text = capsys.readouterr().out
    assert f"basis auto: {'/'.join(map(str, model.basis_counts))}" in text and "coefficients" in text
    assert model.fit["basis"] == list(model.basis_counts) and model.fit["autoBasis"] is True  # kept in the file
    assert model.fit["budget"] == budget and model.fit["coefficients"] in text


def test_cli_rejects_a_bad_budget(tmp_path, capsys):
    photos, lights = relief_capture(count=8, size=16)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    assert main(["relight", "build", str(capture), "-o", str(tmp_path / "m.glb"), "--budget", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--budget" in err[0] and not (tmp_path / "m.glb").exists()


def test_auto_beats_the_old_default_on_held_out_lights_of_the_relief(tmp_path):
    folder = write_light_stage_capture(tmp_path / "stage", 32, 8, (128, 96))
    capture = load_capture(folder)
    info = json.loads((folder / INFO_FILE).read_text())
    names = [p.name for p in capture.images]
    train, test = ([names.index(n) for n in info[k]] for k in ("train", "test"))
    photos = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
    mask = capture.mask(0)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    photos, mask = photos[:, rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1], mask[rows[0]:rows[-1] + 1,
                                                                               cols[0]:cols[-1] + 1]
    lights = to_surface_frame(np.stack([light.direction for light in capture.lights]))
    linear = _linear(photos[train])
    old = fit_relightable(linear, lights[train], DynamicTextureConfig(basis=(6, 2, 2)), coefficients="rbf").stored()
    budget = old.nbytes() / mask.size
    new = fit_relightable(linear, lights[train], basis="auto", budget=budget).stored()
    assert new.nbytes() / mask.size <= budget

    def score(model):
        return np.mean([psnr(linear_to_srgb8(model.texture_at(lights[j])), photos[j], mask) for j in test])

    # measured: old 27.99 dB, auto 28.47 dB (5/3/3 in place of 6/2/2, at the old model's size)
    assert score(new) > score(old)


def test_the_table_chosen_by_validation_predicts_held_out_lights_better_than_a_fixed_one():
    # a smooth function sampled by a dense dome: the 32² point-sampled table's bilinear error is what is left, so
    # validation must pick a finer or least-squares table, and that table must be nearer on lights it never saw
    d, q = cap(60, 1), cap(400, 2)
    y = smooth(d)
    weights = np.ones(y.shape[1])
    options = [(r, bake) for r in (32, 48) for bake in ("samples", "least-squares")]
    (r, bake), errors = choose_table(d, y, "rbf-loo", weights, options)
    assert (r, bake) != (32, "samples") and errors[f"{r}/{bake}"] == 1.0 and errors["32/samples"] > 1.0
    function, _ = cf.fit_function(d, y, "rbf-loo", column_weights=weights)
    chosen, fixed = build_lut(function, r, "hemisphere", bake), build_lut(function, 32, "hemisphere")
    assert rms(lookup(chosen, q), smooth(q)) < rms(lookup(fixed, q), smooth(q))


def test_the_table_choice_stays_within_the_budget_and_is_recorded():
    photos, lights = relief_capture(count=16, size=64)
    for budget in (4.5, 40.0):
        model, report = fit_relightable_report(_linear(photos), to_surface_frame(lights), basis="auto", budget=budget)
        assert model.nbytes() / (64 * 64) <= budget
        record = report.record()["table"]  # what the model file keeps (DynamicModel.fit)
        assert model.lut.resolution == report.table[0] == record["resolution"] and record["bake"] == report.table[1]
        assert f"{report.table[0]}² {report.table[1]}" in report.summary() and min(record["heldOutError"].values()) == 1
    # a fixed resolution is kept as given, point-sampled, without validating the table
    model, report = fit_relightable_report(_linear(photos), to_surface_frame(lights), None, 16, basis="auto")
    assert model.lut.resolution == 16 and report.table == (16, "samples") and not report.table_errors
