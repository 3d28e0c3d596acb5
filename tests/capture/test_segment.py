"""Statistical colour segmentation (thesis §3.2.1): real-data agreement and the model's properties."""

from __future__ import annotations

import numpy as np
import pytest

from strata.capture.segment import (
    BackgroundModel,
    Rect,
    SegmentConfig,
    clean_mask,
    crop,
    fill_holes,
    fit_background,
    fit_background_rects,
    keep_largest,
    mask_from_alpha,
    segment,
    threshold_recipe,
)
from strata.core.errors import InputError
from strata.core.images import list_images, read_image
from strata.eval.silhouette import mask_iou

LEGO_VIEWS = (0, 27, 42, 66)
# Background of the dino photos, as a user would mark it: a black corner, the cloth strips at the left of
# two views and a lit fold of the cloth next to the object (view index, rectangle).
DINO_RECTS = ((0, Rect(540, 380, 640, 480)), (5, Rect(0, 0, 120, 480)), (5, Rect(240, 60, 300, 120)),
              (15, Rect(0, 0, 100, 480)))
DINO_TAU = 15.0
RECIPE_LIKE = {"close_radius": 7, "grow": 3}  # the README's dilate 10 / erode 7


def composite(rgba: np.ndarray, seed: int, colour=(70.0, 120.0, 165.0), sigma: float = 6.0) -> np.ndarray:
    """An RGBA render over a coloured background with Gaussian noise and an 8-level diagonal gradient."""
    rng = np.random.default_rng(seed)
    h, w = rgba.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    ramp = 4.0 * (xx / w + yy / h)
    background = np.asarray(colour) + ramp[:, :, None] + rng.normal(0.0, sigma, (h, w, 3))
    alpha = rgba[:, :, 3:4] / 255.0
    out = alpha * rgba[:, :, :3] + (1.0 - alpha) * background
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("colour", [(70.0, 120.0, 165.0), (170.0, 80.0, 90.0)], ids=["blue", "red"])
def test_lego_composite_matches_alpha(lego_dir, colour):
    scores = []
    for view in LEGO_VIEWS:
        rgba = read_image(lego_dir / "train" / f"r_{view}.png")
        image = composite(rgba, view, colour)
        model = fit_background_rects([(image, Rect(0, 0, 120, 120))])
        scores.append(mask_iou(segment(image, model), mask_from_alpha(rgba)))
    print(f"lego composite {colour}: IoU mean {np.mean(scores):.4f} worst {np.min(scores):.4f}")
    assert min(scores) >= 0.98, scores


@pytest.fixture(scope="module")
def dino_images(dino_dir) -> list[np.ndarray]:
    return [read_image(p) for p in list_images(dino_dir)]


def test_dino_matches_readme_recipe(dino_images):
    recipes = [threshold_recipe(im) for im in dino_images]
    assert len(dino_images) == 16
    for i, rect in DINO_RECTS:  # the rectangles really are background
        assert not recipes[i][rect.y0:rect.y1, rect.x0:rect.x1].any()
    model = fit_background_rects([(dino_images[i], rect) for i, rect in DINO_RECTS])
    config = SegmentConfig(tau=DINO_TAU, **RECIPE_LIKE)
    scores = [mask_iou(segment(im, model, config), rec) for im, rec in zip(dino_images, recipes, strict=True)]
    print(f"dino vs recipe: IoU mean {np.mean(scores):.4f} worst {np.min(scores):.4f}")
    assert min(scores) >= 0.98, np.round(scores, 4)


def test_dino_default_tau_errs_toward_the_object(dino_images):
    """At the default τ the cloth may join the object, but nothing above the recipe's threshold is lost."""
    model = fit_background_rects([(dino_images[i], rect) for i, rect in DINO_RECTS])
    for image in dino_images[::3]:
        mask = segment(image, model)
        assert not (threshold_recipe(image, dilate=0, erode=0) & ~mask).any()
        assert mask_iou(mask, threshold_recipe(image)) > 0.9


def test_recipe_is_threshold_plus_grown_closing(dino_images):
    """dilate 10 / erode 7 is the clean-up's closing of radius 7 grown by 3 px, exactly."""
    config = SegmentConfig(open_radius=0, keep_components=0, **RECIPE_LIKE)
    for image in dino_images[:4]:
        raw = threshold_recipe(image, dilate=0, erode=0)
        np.testing.assert_array_equal(clean_mask(raw, config), threshold_recipe(image))


def _synthetic(seed: int = 0, colour=(60.0, 110.0, 90.0), h: int = 80, w: int = 100):
    """Anisotropic noisy background with a 30×40 object of another colour; returns (float image, truth)."""
    rng = np.random.default_rng(seed)
    mix = np.array([[6.0, 1.0, 0.0], [2.0, 4.0, 1.0], [0.0, 1.5, 8.0]])
    image = np.asarray(colour) + rng.normal(size=(h, w, 3)) @ mix.T
    truth = np.zeros((h, w), bool)
    truth[30:60, 40:80] = True
    image[truth] = np.array([150.0, 60.0, 40.0]) + rng.normal(0.0, 5.0, (truth.sum(), 3))
    return image, truth


def test_whitened_distance_is_invariant_to_colour_scaling_and_mixing():
    image, truth = _synthetic()
    rect = Rect(0, 0, 30, 30)
    model = fit_background_rects([(image, rect)])
    assert model.variances.min() > model.noise_floor  # the floor is not involved
    base = model.distance(image)
    mask = segment(image, model)
    assert mask_iou(mask, truth) > 0.99
    mixing = np.array([[0.5, 0.2, 0.0], [0.1, 2.0, 0.3], [0.0, -0.4, 1.5]])
    for transformed in (2.5 * image, 0.7 * image + 20.0, image @ mixing.T + (5.0, -3.0, 8.0)):
        other = fit_background_rects([(transformed, rect)])
        np.testing.assert_allclose(other.distance(transformed), base, rtol=1e-4, atol=1e-4)
        np.testing.assert_array_equal(segment(transformed, other), mask)


def test_whitening_is_mahalanobis_distance():
    image, _ = _synthetic(seed=3)
    samples = crop(image, Rect(0, 0, 30, 30))
    model = fit_background([samples])
    inv = np.linalg.inv(np.cov(samples.T))
    c = image[50, 60] - samples.mean(axis=0)
    assert model.distance(image)[50, 60] == pytest.approx(np.sqrt(c @ inv @ c), rel=1e-5)


def test_uniform_background_uses_the_noise_floor():
    image = np.empty((40, 50, 3), np.uint8)
    image[:] = (40, 80, 120)
    image[10:30, 20:40] = (40, 80, 128)  # 8 levels off in one channel: 8 / sqrt(2) = 5.66 floor sigmas
    model = fit_background_rects([(image, Rect(0, 0, 10, 10))])
    np.testing.assert_array_equal(model.variances, 0.0)
    d = model.distance(image)
    assert d[0, 0] == 0.0
    assert d[15, 25] == pytest.approx(8.0 / np.sqrt(2.0), rel=1e-6)
    exact = SegmentConfig(open_radius=0)  # a disk opening would round the square's corners
    mask = segment(image, model, exact)
    np.testing.assert_array_equal(mask[10:30, 20:40], True)
    assert mask.sum() == 400
    assert not segment(image, model, SegmentConfig(tau=6.0)).any()  # 5.66 < 6: all background


def test_rectangles_from_two_images_are_pooled():
    first, truth1 = _synthetic(seed=1, colour=(60.0, 110.0, 90.0))
    second, truth2 = _synthetic(seed=2, colour=(90.0, 125.0, 80.0))  # the light changed between shots
    r1, r2 = Rect(0, 0, 30, 30), Rect(70, 60, 100, 80)
    model = fit_background_rects([(first, r1), (second, r2)])
    pooled = fit_background([np.concatenate([crop(first, r1), crop(second, r2)])])
    np.testing.assert_allclose(model.mean, pooled.mean)
    np.testing.assert_allclose(model.variances, pooled.variances)
    assert mask_iou(segment(first, model), truth1) > 0.99
    assert mask_iou(segment(second, model), truth2) > 0.99
    only_first = fit_background_rects([(first, r1)])
    assert mask_iou(segment(second, only_first), truth2) < 0.5  # one image's background does not cover the other


@pytest.mark.parametrize("rect, what", [(Rect(90, 0, 101, 30), "inside"), (Rect(10, 10, 5, 20), "inside"),
                                        (Rect(-1, 0, 10, 10), "inside"), (Rect(0, 0, 3, 3), "fewer")])
def test_bad_rectangles(rect, what):
    image, _ = _synthetic()
    with pytest.raises(InputError, match=what) as err:
        crop(image, rect, "view.png")
    assert err.value.source == "view.png"


def test_channel_handling():
    grey = np.full((20, 20), 50, np.uint8)
    grey[5:15, 5:15] = 200
    model = fit_background_rects([(grey, Rect(0, 0, 20, 4))])
    assert model.mean.shape == (1,)
    assert segment(grey, model, SegmentConfig(open_radius=0)).sum() == 100
    rgba = np.dstack([np.full((20, 20, 3), 50, np.uint8), np.full((20, 20), 255, np.uint8)])
    with pytest.raises(InputError, match="channels"):
        model.distance(rgba)  # colour image against a grey model
    with pytest.raises(InputError, match="alpha"):
        mask_from_alpha(rgba[:, :, :3], "x.png")
    assert mask_from_alpha(rgba).all()


def test_components_and_holes():
    mask = np.zeros((60, 60), bool)
    mask[10:50, 10:50] = True
    mask[20:24, 20:24] = False  # small hole: 16 px
    mask[30:45, 30:45] = False  # large hole: 225 px
    mask[2:5, 55:58] = True  # speck
    mask[0:10, 0:3] = True  # a blob on the border
    assert not keep_largest(mask)[3, 56] and not keep_largest(mask)[0, 0]
    assert keep_largest(mask, count=0, min_area=20)[0, 0] and not keep_largest(mask, count=0, min_area=20)[3, 56]
    filled = fill_holes(mask, 100)
    assert filled[20:24, 20:24].all() and not filled[30:45, 30:45].any()
    assert not fill_holes(mask, 1000)[0:10, 3:10].all()  # background touching the border is never a hole


def test_config_validation():
    with pytest.raises(InputError, match="tau"):
        SegmentConfig(tau=0.0)
    with pytest.raises(InputError, match="close_radius"):
        SegmentConfig(close_radius=-1)
    with pytest.raises(InputError, match="channel counts"):
        fit_background([np.zeros((20, 3)), np.zeros((20, 1))])
    assert isinstance(fit_background([np.zeros((20, 3))]), BackgroundModel)
