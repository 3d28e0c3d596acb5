"""Photometric stereo (issue 15): L2 and robust normals on a synthetic relief with cast shadows and highlights,
input checks, the 16-bit normal PNG, and SynthRTI's ground-truth normal convention."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from strata.core.errors import InputError
from strata.model import photometric_stereo as ps
from strata.model.normal_integration import height_to_normals, integrate_normals

N = 64
ARC = np.stack([np.cos(np.linspace(0.3, 2.8, 5)), np.zeros(5), np.sin(np.linspace(0.3, 2.8, 5))], axis=1)


def relief(n: int = N) -> np.ndarray:
    """A height field (pixel units) with steep bumps and a ridge: slopes up to ~50°, so low lights cast shadows."""
    r, c = np.mgrid[0:n, 0:n].astype(np.float64) / n
    h = 9.0 * np.exp(-((c - 0.32) ** 2 + (r - 0.35) ** 2) / 0.012)
    h += 6.0 * np.exp(-((c - 0.7) ** 2 + (r - 0.65) ** 2) / 0.008)
    h += 4.0 * np.exp(-((c + r - 1.1) ** 2) / 0.004) * np.exp(-((c - r) ** 2) / 0.2)
    return h * n / 64.0


def dome(rings=((15, 10), (30, 10), (50, 10), (70, 6), (90, 1))) -> np.ndarray:
    """Unit surface-frame lights on rings of (elevation in degrees, count), staggered in azimuth."""
    out = []
    for k, (elevation, count) in enumerate(rings):
        e = np.radians(elevation)
        for j in range(count):
            a = 2 * np.pi * (j + 0.5 * k) / count
            out.append([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    out = np.array(out)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def cast_shadow(height: np.ndarray, light: np.ndarray) -> np.ndarray:
    """1 where the surface point sees the distant light over the height field, 0 where the relief blocks it."""
    horizontal = np.hypot(light[0], light[1])
    if horizontal < 1e-9:
        return np.ones_like(height)
    d_col, d_row = light[0] / horizontal, -light[1] / horizontal  # surface y up = rows decreasing
    rise = light[2] / horizontal
    r, c = np.mgrid[0:height.shape[0], 0:height.shape[1]].astype(np.float64)
    lit = np.ones(height.shape, bool)
    for t in np.arange(1.0, max(height.shape), 0.5):
        ahead = map_coordinates(height, [r + t * d_row, c + t * d_col], order=1, mode="nearest")
        lit &= ahead <= height + t * rise + 1e-9
    return lit.astype(np.float64)


def render(height, lights, albedo, *, shadows=True, specular=0.0, shininess=100.0, fill=0.0):
    """Linear RGB images (m, H, W, 3): Lambert with cast shadows and a Blinn–Phong highlight, camera along +z; a
    cast shadow is lit by ``fill`` (ρ · fill: not black, so the fit must refuse it, not just skip a zero)."""
    normals = height_to_normals(height).astype(np.float64)
    images = []
    for light in lights:
        cos = np.maximum(normals @ light, 0.0)
        visible = cast_shadow(height, light)[..., None] if shadows else 1.0
        half = light + np.array([0.0, 0.0, 1.0])
        half /= np.linalg.norm(half)
        gloss = specular * np.maximum(normals @ half, 0.0) ** shininess * (cos > 0)
        images.append(visible * (albedo * cos[..., None] + gloss[..., None]) + (1.0 - visible) * fill * albedo)
    return np.array(images, np.float32), normals


@pytest.fixture(scope="module")
def scene():
    height = relief()
    lights = dome()
    rng = np.random.default_rng(3)
    albedo = np.clip(0.6 + 0.1 * rng.standard_normal((N, N, 3)), 0.3, 0.9) * [1.0, 0.8, 0.6]
    images, normals = render(height, lights, albedo, specular=0.5, fill=0.05)
    return height, lights, albedo, images, normals


def test_exact_on_lambertian_without_shadows():
    height = 0.25 * relief()  # gentle: every light in front of every normal
    lights = dome(((40, 8), (65, 8), (90, 1)))
    albedo = np.full((N, N, 3), 0.5) * [1.0, 0.5, 0.25]
    images, normals = render(height, lights, albedo, shadows=False)
    assert (np.einsum("hwc,mc->mhw", normals, lights) > 0).all()
    for est in (ps.l2_normals(images, lights), ps.robust_normals(images, lights)):
        assert est.normals.dtype == np.float32 and est.normals.shape == (N, N, 3)
        assert est.valid.all()
        assert ps.angular_error(est.normals, normals).max() < 1e-3
        np.testing.assert_allclose(est.albedo, albedo, atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(est.normals, axis=2), 1.0, atol=1e-6)


def test_robust_beats_l2_with_cast_shadows_and_highlights(scene):
    height, lights, albedo, images, normals = scene
    facing = np.einsum("hwc,mc->mhw", normals, lights) > 0
    blocked = np.array([cast_shadow(height, light) == 0 for light in lights])
    assert (facing & blocked).sum() > 0.03 * facing.sum()  # the scene does have cast shadows
    l2 = ps.l2_normals(images, lights)
    base = ps.angular_error(l2.normals, normals).mean()
    errors = {}
    for method in ps.ROBUST_METHODS:
        est = ps.robust_normals(images, lights, method=method)
        assert est.valid.all()
        errors[method] = ps.angular_error(est.normals, normals).mean()
    # measured: L2 1.75°, l1 0.043°, cauchy 0.023°, tukey 0.010°; trimmed (the brightest half dropped, no dark
    # ones) 3.4°: its default keeps the lit-by-fill shadows
    assert base > 1.0
    assert errors[ps.DEFAULT_METHOD] < 0.1 * base
    assert errors["cauchy"] < 0.1 * base and errors["tukey"] < 0.1 * base
    assert ps.angular_error(ps.robust_normals(images, lights, method="trimmed", trim=(0.3, 0.3)).normals,
                            normals).mean() < 0.5 * base
    est = ps.robust_normals(images, lights)
    good = ps.angular_error(est.normals, normals) < 0.5
    assert good.mean() > 0.95
    assert np.abs(est.albedo - albedo)[good].max() < 0.05


def test_robust_normals_integrate_to_the_relief(scene):
    height, lights, _, images, _ = scene
    est = ps.robust_normals(images, lights)
    z = integrate_normals(est.normals)
    truth = height - height.mean()
    assert np.sqrt(np.mean((z - truth) ** 2)) < 0.02 * np.ptp(height)


def test_too_few_lit_observations_are_invalid(scene):
    _, lights, _, images, _ = scene
    images = images.copy()
    images[:, 5, 7] = 0.0
    images[:2, 5, 7] = 0.4  # two lit observations: the normal is not determined
    images[:, 9, 9] = 0.0  # never lit
    mask = np.ones((N, N), bool)
    mask[0, 0] = False
    for est in (ps.l2_normals(images, lights, mask=mask), ps.robust_normals(images, lights, mask=mask)):
        assert not est.valid[5, 7] and not est.valid[9, 9] and not est.valid[0, 0]
        assert est.lit[5, 7] == 2 and est.lit[9, 9] == 0
        assert est.valid.sum() == N * N - 3
        np.testing.assert_array_equal(est.normals[~est.valid], [[0, 0, 1]] * 3)
        assert (est.albedo[~est.valid] == 0).all()


def test_grey_images_and_luminance(scene):
    _, lights, _, images, _ = scene
    grey = ps.luminance(images)
    assert grey.shape == images.shape[:3]
    a = ps.robust_normals(images, lights)
    b = ps.robust_normals(grey, lights)
    assert b.albedo.shape == (N, N, 1)
    np.testing.assert_allclose(a.normals, b.normals, atol=1e-5)


@pytest.mark.parametrize(("call", "field"), [
    (lambda im, li: ps.l2_normals(im[:, :, :, :2], li), "shape"),
    (lambda im, li: ps.l2_normals(im[0], li), "count"),
    (lambda im, li: ps.l2_normals(np.where(np.arange(N)[None, :, None, None] == 3, np.nan, im), li), "image 0"),
    (lambda im, li: ps.l2_normals(im, li * 1.1), "light 0"),
    (lambda im, li: ps.l2_normals(im, li[:-1]), "count"),
    (lambda im, li: ps.l2_normals(im[:2], li[:2]), "count"),
    (lambda im, li: ps.l2_normals(im[:5], ARC), "directions"),  # all in the x–z plane
    (lambda im, li: ps.l2_normals(im, np.where(np.arange(3) == 2, np.nan, li)), "light 0"),
    (lambda im, li: ps.l2_normals(im, li, mask=np.ones((N, N + 1), bool)), "shape"),
    (lambda im, li: ps.robust_normals(im, li, method="median"), "method"),
    (lambda im, li: ps.robust_normals(im, li, trim=(0.5, 0.5)), "trim"),
    (lambda im, li: ps.robust_normals(im, li, iterations=0), "iterations"),
    (lambda im, li: ps.robust_normals(im, li, shadow=1.0), "shadow"),
    (lambda im, li: ps.robust_normals(im, li, min_lit=2), "min_lit"),
])
def test_bad_inputs_raise(scene, call, field):
    _, lights, _, images, _ = scene
    with pytest.raises(InputError) as info:
        call(images[:, :, :, :], lights)
    assert info.value.field == field


def test_coplanar_lights_are_refused():
    lights = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0.6, 0.8, 0]])  # all on the horizon
    with pytest.raises(InputError, match="coplanar"):
        ps.l2_normals(np.ones((4, 2, 2), np.float32), lights)


def test_normal_png_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    n = rng.standard_normal((23, 31, 3))
    n[..., 2] = np.abs(n[..., 2])
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n[0, 0] = [-1.0, 0.0, 0.0]  # the ends of the range
    n[0, 1] = [0.0, 0.0, 1.0]
    n[0, 2] = [0.0, 1.0, 0.0]
    valid = np.ones((23, 31), bool)
    valid[4, 5] = False
    path = tmp_path / "normals.png"
    ps.write_normal_png(path, n, valid)
    back, ok = ps.read_normal_png(path)
    assert back.shape == (23, 31, 3) and back.dtype == np.float32
    np.testing.assert_array_equal(ok, valid)
    assert np.abs(back[valid] - n[valid]).max() <= 1.0 / 65535 + 1e-7
    np.testing.assert_array_equal(ps.normals_to_png16(n)[0, 1], [32768, 32768, 65535])
    np.testing.assert_array_equal(ps.normals_to_png16(n)[0, 0], [0, 32768, 32768])
    np.testing.assert_array_equal(ps.normals_to_png16(n)[0, 2], [32768, 65535, 32768])
    np.testing.assert_array_equal(ps.normals_to_png16(n, valid)[4, 5], [0, 0, 0])
    ps.write_normal_png(path, back, ok)  # decoded values encode to the same bytes
    again, _ = ps.read_normal_png(path)
    np.testing.assert_array_equal(again, back)


def test_normal_png_reader_errors(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(InputError, match="readable"):
        ps.read_normal_png(bad)
    with pytest.raises(InputError):
        ps.read_normal_png(tmp_path / "missing.png")
    with pytest.raises(InputError):
        ps.write_normal_png(tmp_path / "x.png", np.zeros((4, 4, 2)))


def test_synthrti_normals_convention(synthrti_dir):
    """SynthRTI's normals.png is (n + 1) / 2 in the surface frame with y up and row 0 at the top: Woodham's normals
    from material1 (matte) agree with it as read, and not with y flipped or the rows flipped."""
    from strata.capture.formats import load_capture
    from strata.core.colour import srgb_to_linear

    folder = synthrti_dir / "material1" / "Dome"
    truth, ok = ps.read_normal_png(folder / "normals.png")
    assert ok.all() and truth.shape == (320, 320, 3)
    capture = load_capture(folder)
    window = np.s_[96:224, 96:224]
    photos = np.stack([capture.image(i)[window][..., :3] for i in range(len(capture))])
    lights = np.array([light.direction for light in capture.lights]) * [1.0, -1.0, -1.0]
    est = ps.l2_normals(srgb_to_linear(photos / 255.0), lights)
    t = truth[window]
    corr = [np.corrcoef(est.normals[..., k].ravel(), t[..., k].ravel())[0, 1] for k in range(2)]
    flipped = np.corrcoef(est.normals[..., 1].ravel(), -t[..., 1].ravel())[0, 1]
    rows = np.corrcoef(est.normals[..., 1].ravel(), t[::-1, :, 1].ravel())[0, 1]
    assert min(corr) > 0.45 and flipped < -0.45 and abs(rows) < 0.2
    as_read = ps.angular_error(est.normals, t).mean()
    assert as_read < ps.angular_error(est.normals, t * [1, -1, 1]).mean() - 0.2


def test_synthrti_robust_meets_the_target_on_every_material(synthrti_dir):
    """Issue 15's target: the default robust fit's mean angular error at least 30 % below L2's on every material
    of Object1 (fitted on Dome's 49 lights; every 4th pixel each way, which gives the full frame's numbers to
    within 0.01°: measured reductions 41, 91, 76, 43, 77, 46, 47, 58 %)."""
    from strata.capture.formats import load_capture
    from strata.core.colour import srgb_to_linear

    every = np.s_[2::4, 2::4]
    for k in range(1, 9):
        folder = synthrti_dir / f"material{k}" / "Dome"
        truth, _ = ps.read_normal_png(folder / "normals.png")
        capture = load_capture(folder)
        photos = np.stack([capture.image(i)[every][..., :3] for i in range(len(capture))])
        lights = np.array([light.direction for light in capture.lights]) * [1.0, -1.0, -1.0]
        images = srgb_to_linear(photos / 255.0)
        base = ps.angular_error(ps.l2_normals(images, lights).normals, truth[every]).mean()
        robust = ps.robust_normals(images, lights)
        assert robust.valid.all()
        error = ps.angular_error(robust.normals, truth[every]).mean()
        assert error < 0.7 * base, f"material{k}: {error:.2f}° against L2's {base:.2f}°"
