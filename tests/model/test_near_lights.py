"""Near lights: per-texel directions and falloff, rectification to distant lights, and a relightable model fitted
on rectified near-lit images that relights distant lights better than one fitted on the raw images."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.eval.relight import psnr
from strata.model.near_lights import (
    default_extent,
    dome_positions,
    nominal_directions,
    rectify_near_lights,
    texel_lights,
    texel_points,
)
from strata.model.relightable import fit_relightable_report, image_quad
from strata.synthetic.light_stage import (
    light_directions,
    relief_points,
    render_light_stage,
    scene_layout,
    spiral_directions,
    write_light_stage_capture,
)

SIZE = (128, 96)


def _cap(n: int, seed: int = 0) -> np.ndarray:
    return light_directions(n, 1, seed)[0]


def test_texel_points_are_the_quads_texel_centres():
    pts = texel_points((4, 6))
    corners = image_quad((4, 6)).positions
    x0, x1, y0, y1 = default_extent((4, 6))
    np.testing.assert_allclose((x0, x1, y0, y1), (corners[:, 0].min(), corners[:, 0].max(), corners[:, 1].min(),
                                                  corners[:, 1].max()), rtol=1e-6)
    assert x1 - x0 == 1.0 and np.isclose(y1 - y0, 4 / 6)
    np.testing.assert_allclose(pts[0, 0], [x0 + 1 / 12, y1 - 1 / 12, 0])  # half a texel in from the top-left
    np.testing.assert_allclose(pts.mean(axis=(0, 1)), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.diff(pts[..., 0], axis=1), 1 / 6)
    np.testing.assert_allclose(np.diff(pts[..., 1], axis=0), -1 / 6)
    # the light stage's relief frame is this quad's frame for the relief crop
    np.testing.assert_allclose(relief_points(6, 4), pts)


def test_directions_at_the_centre_are_the_nominal_ones():
    dirs = _cap(20)
    p = dome_positions(dirs, 1.2)
    pts = texel_points((5, 7))  # odd sizes: texel (2, 3) is the origin
    d, gain = texel_lights(p, pts)
    np.testing.assert_allclose(d[:, 2, 3], dirs, atol=1e-12)
    np.testing.assert_allclose(nominal_directions(p), dirs, atol=1e-12)
    np.testing.assert_allclose(gain[:, 2, 3], 1.0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    # every direction points from its texel at the light, and the falloff grows with the distance
    along = p[:, None, None] - pts[None]
    np.testing.assert_allclose(np.cross(d, along), 0.0, atol=1e-12)
    assert (np.einsum("mhwc,mhwc->mhw", d, along) > 0).all()
    np.testing.assert_allclose(gain, (along ** 2).sum(-1) / (p ** 2).sum(1)[:, None, None])
    # off the centre the directions differ, by more for a nearer dome
    spread = [np.degrees(np.arccos(np.clip(np.einsum("mhwc,mc->mhw", texel_lights(dome_positions(dirs, r), pts)[0],
                                                     dirs), -1, 1))).max() for r in (1.0, 4.0)]
    assert spread[0] > 15.0 and spread[0] > 3 * spread[1], spread


def test_dome_positions_with_an_offset_centre():
    dirs = _cap(10)
    p = dome_positions(dirs, 2.0, (0.1, -0.05, 0.02))
    np.testing.assert_allclose(np.linalg.norm(p - [0.1, -0.05, 0.02], axis=1), 2.0)
    n = nominal_directions(p)
    assert np.degrees(np.arccos(np.clip((n * dirs).sum(1), -1, 1))).max() > 0.5  # seen from the origin


def _lambertian(shape, seed=0):
    rng = np.random.default_rng(seed)
    h, w = shape
    normals = np.dstack([rng.uniform(-0.25, 0.25, (h, w)), rng.uniform(-0.25, 0.25, (h, w)), np.ones((h, w))])
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    albedo = rng.uniform(0.2, 0.9, (h, w, 3))
    return normals, albedo


def test_a_lambertian_plate_is_rectified_exactly():
    """A Lambertian texel lit from d gives ρ n·d, affine in d: the RBF's affine term reproduces it, so the
    rectified images are the distant-lit ones (up to rounding), however near the dome."""
    h, w = 24, 32
    normals, albedo = _lambertian((h, w))
    dirs = spiral_directions(24, 0, 0, (35.0, 90.0))[0]
    p = dome_positions(dirs, 1.0)
    d, gain = texel_lights(p, texel_points((h, w)))
    near = albedo[None] * (np.einsum("mhwc,hwc->mhw", d, normals) / gain)[..., None]
    assert near.min() > 0  # every light in front of every normal
    far = albedo[None] * np.einsum("mc,hwc->mhw", dirs, normals)[..., None]
    rect, nominal = rectify_near_lights(near.astype(np.float32), p)
    np.testing.assert_allclose(nominal, dirs, atol=1e-12)
    assert np.abs(rect - far).max() < 1e-5 and np.abs(near - far).max() > 0.1
    # PTM's biquadratic holds d_z only approximately: most of the direction error goes, not all of it
    rect_ptm, _ = rectify_near_lights(near.astype(np.float32), p, method="ptm")
    direction_error = np.abs(near * gain[..., None] - far).mean()  # what is left after the falloff correction
    assert np.abs(rect_ptm - far).mean() < 0.25 * direction_error  # measured: 0.14


@pytest.mark.parametrize("method", ["rbf", "ptm"])
def test_far_lights_leave_the_images_as_they_are(method):
    rng = np.random.default_rng(1)
    images = rng.uniform(0.05, 1.0, (20, 12, 16, 3)).astype(np.float32)
    dirs = _cap(20)
    errors = []
    for radius in (10.0, 1e3, 1e5):
        rect, nominal = rectify_near_lights(images, dome_positions(dirs, radius), method=method)
        np.testing.assert_allclose(nominal, dirs, atol=1e-12)
        errors.append(np.abs(rect - images).max())
    assert errors[2] < 1e-4 and errors[0] > errors[1] > errors[2], errors
    # without the falloff correction nothing but the directions changes
    rect, _ = rectify_near_lights(images, dome_positions(dirs, 1e5), falloff=False, method=method)
    assert np.abs(rect - images).max() < 1e-4


def test_falloff_only_scales_by_the_distance_ratio():
    """For one light X is 1 (a constant interpolant), so only the falloff correction acts."""
    images = np.full((1, 6, 8, 3), 0.5, dtype=np.float32)
    p = np.array([[0.2, 0.1, 0.8]])
    rect, _ = rectify_near_lights(images, p)
    _, gain = texel_lights(p, texel_points((6, 8)))
    np.testing.assert_allclose(rect[0], np.broadcast_to(0.5 * gain[0][..., None], (6, 8, 3)), rtol=1e-6)


def test_a_one_pixel_wide_image_and_a_custom_extent():
    rng = np.random.default_rng(2)
    dirs = _cap(12)
    images = rng.uniform(0.1, 1.0, (12, 5, 1, 3)).astype(np.float32)
    rect, _ = rectify_near_lights(images, dome_positions(dirs, 1e5), extent=(-0.1, 0.1, -0.5, 0.5))
    assert rect.shape == images.shape and np.abs(rect - images).max() < 1e-4


def _crop(image: np.ndarray) -> np.ndarray:
    c0, r0, c1, r1 = scene_layout(*SIZE)["relief"]
    return image[r0:r1, c0:c1].astype(np.float32)


@pytest.fixture(scope="module")
def near_stage():
    train, test = light_directions(30, 8)
    radius = 1.25  # relief widths
    positions = dome_positions(train, radius)
    near = np.stack([_crop(render_light_stage(p, SIZE, point_light=True)) for p in positions])
    held = np.stack([linear_to_srgb8(_crop(render_light_stage(d, SIZE))) for d in test])
    far_train = np.stack([_crop(render_light_stage(d, SIZE)) for d in train])
    return train, test, positions, near, held, far_train


def _held_out_psnr(images, lights, test, held) -> float:
    model = fit_relightable_report(images, lights, basis="auto")[0].stored()
    mask = np.ones(held.shape[1:3], dtype=bool)
    return float(np.mean([psnr(linear_to_srgb8(model.texture_at(d)), held[j], mask) for j, d in enumerate(test)]))


def test_rectified_near_lit_images_relight_distant_lights_better(near_stage):
    """Held-out distant lights, masked PSNR. Measured (128×96, 30 training and 8 held-out lights, dome radius
    1.25 relief widths): raw 19.0 dB, falloff corrected only 25.0 dB, rectified 27.6 dB; the same fit on
    distant-lit training images (the ceiling) 27.8 dB."""
    train, test, positions, near, held, far_train = near_stage
    raw = _held_out_psnr(near, train, test, held)
    gain = texel_lights(positions, texel_points(near.shape[1:3]))[1]
    only_falloff = _held_out_psnr(near * gain[..., None], train, test, held)
    rect, nominal = rectify_near_lights(near, positions)
    rectified = _held_out_psnr(rect, nominal, test, held)
    ceiling = _held_out_psnr(far_train, train, test, held)
    scores = (raw, only_falloff, rectified, ceiling)
    assert rectified > raw + 5.0, scores
    assert rectified > only_falloff + 1.2, scores  # the directions matter, not only the falloff
    assert rectified > ceiling - 1.0, scores


def test_rectified_images_approach_the_distant_lit_ones(near_stage):
    """PSNR of the training images against their distant-lit renders. Measured: raw 21.0 dB, rectified
    36.2 dB (rbf) and 32.7 dB (ptm)."""
    _, _, positions, near, _, far_train = near_stage
    mask = np.ones(near.shape[1:3], dtype=bool)

    def score(images):
        return np.mean([psnr(linear_to_srgb8(a), linear_to_srgb8(b), mask)
                        for a, b in zip(images, far_train, strict=True)])

    scores = {"raw": score(near)}
    for method in ("rbf", "ptm"):
        scores[method] = score(rectify_near_lights(near, positions, method=method)[0])
    assert scores["rbf"] > scores["ptm"] + 1.5 and scores["ptm"] > scores["raw"] + 8.0, scores


def test_point_lights_far_away_render_as_distant_lights():
    d = light_directions(6, 1)[0][3]
    far = render_light_stage(1e6 * d, SIZE, point_light=True)
    assert np.abs(far - render_light_stage(d, SIZE)).max() < 1e-4
    near = render_light_stage(1.0 * d, SIZE, point_light=True)
    assert np.abs(_crop(near) - _crop(render_light_stage(d, SIZE))).mean() > 0.01


def test_a_near_light_capture_records_its_positions(tmp_path):
    import json

    folder = write_light_stage_capture(tmp_path / "near", train=6, test=1, size=SIZE, dome_radius=1.5)
    info = json.loads((folder / "light_stage.json").read_text())
    np.testing.assert_allclose(info["surface_positions"], 1.5 * np.array(info["surface_directions"]))
    assert info["dome_radius"] == 1.5 and info["relief_unit_px"] == max(*(
        info["relief"][b] - info["relief"][a] for a, b in (("col0", "col1"), ("row0", "row1"))))
    plain = write_light_stage_capture(tmp_path / "far", train=6, test=1, size=SIZE)
    assert "dome_radius" not in json.loads((plain / "light_stage.json").read_text())
    with pytest.raises(InputError, match="dome_radius"):
        write_light_stage_capture(tmp_path / "bad", train=6, test=1, size=SIZE, dome_radius=0.0)
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("position, field", [([0.1, 0.2, 0.0], "position"), ([0.1, np.nan, 1.0], "position"),
                                             ([0.0, 0.0, -1.0], "position"), ([1.0, 1.0], "position")])
def test_bad_point_lights_are_refused_by_the_light_stage(position, field):
    with pytest.raises(InputError, match=field):
        render_light_stage(np.array(position), SIZE, point_light=True)


def _good():
    return np.full((8, 4, 5, 3), 0.5, dtype=np.float32), dome_positions(_cap(8), 1.5)


def _set(a: np.ndarray, index, value) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a[index] = value
    return a


@pytest.mark.parametrize("change, field", [
    (lambda im, p: (im, _set(p, (3, 1), np.nan)), "light 3"),
    (lambda im, p: (im, _set(p, (5, 2), -p[5, 2])), "light 5"),  # below the surface plane
    (lambda im, p: (im, _set(p, (2, 2), 0.0)), "light 2"),  # on it
    (lambda im, p: (im, p[:7]), "positions"),
    (lambda im, p: (im, p[:, :2]), "positions"),
    (lambda im, p: (im[..., :2], p), "images"),
    (lambda im, p: (im[0], p), "images"),
    (lambda im, p: (_set(im, (4, 1, 2, 0), np.inf), p), "image 4"),
    (lambda im, p: (im, _set(p, 7, 2 * p[0])), "light 7"),  # the same direction as light 0
])
def test_bad_inputs_are_refused(change, field):
    images, positions = change(*_good())
    with pytest.raises(InputError, match=field):
        rectify_near_lights(images, positions)


def test_bad_options_are_refused():
    images, positions = _good()
    with pytest.raises(InputError, match="method"):
        rectify_near_lights(images, positions, method="cubic")
    with pytest.raises(InputError, match="extent"):
        rectify_near_lights(images, positions, extent=(0.5, -0.5, -0.4, 0.4))
    with pytest.raises(InputError, match="extent"):
        rectify_near_lights(images, positions, extent=(0.0, 1.0, 0.0))
    with pytest.raises(InputError, match="6 PTM terms"):
        rectify_near_lights(images[:5], positions[:5], method="ptm")
    with pytest.raises(InputError, match="radius"):
        dome_positions(_cap(4), -1.0)
    with pytest.raises(InputError, match="radius"):
        dome_positions(_cap(4), np.inf)
    with pytest.raises(InputError, match="centre"):
        dome_positions(_cap(4), 1.0, (0.0, 0.0))
    with pytest.raises(InputError, match="light 0"):
        dome_positions(2 * _cap(4), 1.0)  # not unit
