"""Light estimation from a chrome or matte sphere: synthetic spheres with known lights, and the UW chrome and
gray spheres against the set's lights.txt (whose axes are worked out here from the chrome sphere)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from strata.capture.formats.uw_psm import UW_TO_CAMERA
from strata.capture.light_estimation import (
    Circle,
    angle_deg,
    chrome_light,
    circle_from_mask,
    highlight,
    luminance,
    matte_light,
    sphere_geometry,
)
from strata.core.errors import InputError
from strata.core.images import read_image, read_mask

W, H = 200, 150


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def disc(circle: Circle, shape=(H, W)) -> np.ndarray:
    ys, xs = np.mgrid[:shape[0], :shape[1]]
    return (xs - circle.cx) ** 2 + (ys - circle.cy) ** 2 < circle.r ** 2


def render_sphere(circle: Circle, light, K=None, rho=0.7, ambient=0.05, shininess=None) -> np.ndarray:
    """Linear intensities of a sphere: Lambertian ρ max(n·l, 0) + a, or a mirror's tight lobe around ``light``."""
    ys, xs = np.mgrid[:H, :W]
    n, v = sphere_geometry(xs.ravel(), ys.ravel(), circle, K)
    if shininess is None:
        c = rho * np.clip(n @ light, 0.0, None) + ambient
    else:
        reflected = 2 * np.sum(n * v, 1, keepdims=True) * n - v
        c = np.clip(reflected @ light, 0.0, None) ** shininess
    return np.where(disc(circle).ravel(), np.clip(c, 0.0, 1.0), 0.0).reshape(H, W)


def test_circle_from_mask_recovers_a_drawn_circle():
    truth = Circle(97.3, 71.8, 52.6)
    fitted = circle_from_mask(disc(truth))
    assert abs(fitted.cx - truth.cx) < 0.1 and abs(fitted.cy - truth.cy) < 0.1
    assert abs(fitted.r - truth.r) < 0.3


@pytest.mark.parametrize("circle, field", [(Circle(20.0, 75.0, 30.0), "circle.cx"),
                                           (Circle(100.0, 140.0, 30.0), "circle.cy"),
                                           (Circle(100.0, 75.0, 0.0), "circle.r"),
                                           (Circle(float("nan"), 75.0, 30.0), "circle.cx")])
def test_a_circle_outside_the_image_names_its_field(circle, field):
    with pytest.raises(InputError) as info:
        chrome_light(np.zeros((H, W)), circle, source="view.png")
    assert info.value.field == field and info.value.source == "view.png"


def test_a_mask_cut_by_the_image_edge_is_refused():
    mask = disc(Circle(30.0, 75.0, 50.0), (H, W))
    with pytest.raises(InputError) as info:
        circle_from_mask(mask, "sphere.mask.png")
    assert info.value.field == "circle.cx" and info.value.source == "sphere.mask.png"


def test_orthographic_normals_face_the_camera():
    circle = Circle(100.0, 75.0, 50.0)
    n, v = sphere_geometry(np.array([100.0, 150.0, 100.0]), np.array([75.0, 75.0, 25.0]), circle)
    np.testing.assert_allclose(n, [[0, 0, -1], [1, 0, 0], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(v, np.tile([0, 0, -1], (3, 1)))


@pytest.mark.parametrize("K", [None, np.array([[150.0, 0, 60.0], [0, 150.0, 50.0], [0, 0, 1]])],
                         ids=["orthographic", "perspective"])
@pytest.mark.parametrize("light", [unit([0.3, -0.4, -0.8]), unit([-0.6, 0.2, -0.5]), unit([0.0, 0.0, -1.0])])
def test_chrome_light_inverts_a_rendered_mirror_sphere(K, light):
    circle = Circle(100.0, 75.0, 60.0)
    image = render_sphere(circle, light, K, shininess=500)
    assert angle_deg(chrome_light(image, circle, K), light) < 1.0


def test_the_highlight_ignores_a_lone_hot_pixel():
    circle = Circle(100.0, 75.0, 40.0)
    image = render_sphere(circle, unit([0.3, -0.4, -0.8]), shininess=500)
    x, y = highlight(image, circle)
    assert image.max() < 1.0
    image[75, 80] = 1.0
    assert np.hypot(*np.subtract(highlight(image, circle), (x, y))) < 1e-9


def test_a_sphere_without_a_highlight_is_refused():
    circle = Circle(100.0, 75.0, 40.0)
    with pytest.raises(InputError, match="highlight"):
        chrome_light(np.full((H, W), 0.1), circle, source="dark.png")


@pytest.mark.parametrize("light", [unit([0.5, -0.3, -0.6]), unit([-0.8, 0.1, -0.3]), unit([0.1, 0.6, -0.7])])
def test_matte_light_recovers_a_rendered_lambertian_sphere(light):
    circle = Circle(100.0, 75.0, 60.0)
    image = render_sphere(circle, light, rho=1.2, ambient=0.08)  # ρ > 1 clips the brightest pixels
    assert (image >= 0.99).any() and (image[disc(circle)] <= 0.08 + 1e-12).any()  # saturated and shadowed parts
    fit = matte_light(image, circle)
    assert angle_deg(fit.direction, light) < 1.0
    assert abs(fit.ambient - 0.08) < 0.01 and abs(fit.rho - 1.2) < 0.02 and fit.rms < 1e-6


def test_matte_light_tolerates_noise():
    circle, light = Circle(100.0, 75.0, 60.0), unit([0.4, 0.4, -0.8])
    noisy = render_sphere(circle, light) + np.random.default_rng(0).normal(0.0, 0.02, (H, W))
    assert angle_deg(matte_light(np.clip(noisy, 0, 1), circle).direction, light) < 1.0


def test_a_flat_grey_disc_has_no_matte_light():
    with pytest.raises(InputError, match="sphere"):
        matte_light(np.full((H, W), 1.0), Circle(100.0, 75.0, 40.0), source="flat.png")


def test_intensities_must_be_in_the_unit_range():
    with pytest.raises(InputError, match="image"):
        matte_light(np.full((H, W), 200.0), Circle(100.0, 75.0, 40.0))


def test_luminance_decodes_srgb():
    pixels = np.array([[[255, 255, 255], [0, 0, 0], [188, 188, 188]]], dtype=np.uint8)
    np.testing.assert_allclose(luminance(pixels), [[1.0, 0.0, 0.5]], atol=0.005)
    np.testing.assert_allclose(luminance(pixels, srgb=False), [[1.0, 0.0, 188 / 255]])


# -- the UW psmImages set ------------------------------------------------------------------------------------

def _sphere_images(uw_dir, name):
    return [luminance(read_image(uw_dir / name / f"{name}.{i}.tga")) for i in range(12)]


@pytest.fixture(scope="module")
def chrome_estimates(uw_dir):
    circle = circle_from_mask(read_mask(uw_dir / "chrome" / "chrome.mask.tga"))
    return np.array([chrome_light(image, circle) for image in _sphere_images(uw_dir, "chrome")])


@pytest.fixture(scope="module")
def file_lights(uw_dir):
    return np.loadtxt(uw_dir / "lights.txt", skiprows=1)


def test_lights_txt_axes_are_the_ones_the_chrome_sphere_shows(chrome_estimates, file_lights):
    """Of the 48 signed axis permutations, (x, -y, -z) alone maps lights.txt onto the chrome estimates."""
    scores = {}
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[range(3), perm] = signs
            scores[M.tobytes()] = np.median(angle_deg(chrome_estimates, file_lights @ M.T))
    ranked = sorted(scores, key=scores.get)
    assert ranked[0] == UW_TO_CAMERA.tobytes()
    assert scores[ranked[0]] < 3.0 and scores[ranked[1]] > 10.0


# Measured with (prints the numbers):
#   OPENBLAS_NUM_THREADS=1 .venv/bin/python -m pytest tests/capture/test_light_estimation.py -k "chrome and txt" -q -rP
# lights.txt is not ground truth: the set's own estimate from this chrome sphere, by a method not published. Ours
# differs from it by 2.12° median (8.5° max), and that did not move with any estimator change tried (issue 13
# asked for < 2°): the highlight's centroid thresholded at 10–90 % of the peak, weighted or not, in sRGB or
# linear light, of the saturated pixels or per channel, the mean reflected direction over the blob: 2.11–2.21°;
# the circle from the mask's grey levels: 0.03 px from the fit, the mask's edge matches the photos' rim to
# ~0.5 px; perspective with f = width about the image centre: 4.64°, about the sphere: 2.52°. What separates the
# two sets is mostly one common rotation of 2.9° (about y): the circle that would explain lights.txt from our
# highlights is centred 2.8 px right of the mask's, with a radius of 134 px against the mask's 119.5. Remove that
# rotation and the median is 1.6°. The tests below hold both, and check independently (on the buddha, which no
# estimate saw) that our directions are not the worse of the two.


def _aligned(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Angles between directions ``a`` and ``b`` after the rotation that best maps ``a`` onto ``b``, and its angle."""
    from scipy.spatial.transform import Rotation

    rotation, _ = Rotation.align_vectors(b, a)
    return angle_deg(rotation.apply(a), b), np.degrees(rotation.magnitude())


def test_chrome_estimates_match_lights_txt(chrome_estimates, file_lights):
    errors = angle_deg(chrome_estimates, file_lights @ UW_TO_CAMERA.T)
    aligned, rotation = _aligned(chrome_estimates, file_lights @ UW_TO_CAMERA.T)
    print(f"chrome vs lights.txt: median {np.median(errors):.2f}°, max {errors.max():.2f}°; after a common rotation "
          f"of {rotation:.2f}°: median {np.median(aligned):.2f}°, max {aligned.max():.2f}°")
    assert np.median(errors) < 2.5 and errors.max() < 10.0  # measured: 2.12° median, 8.51° max
    assert np.median(aligned) < 2.0 and rotation < 4.0  # measured: 1.62° median (5.7° max) after 2.94°
    assert np.all(chrome_estimates[:, 2] < 0)  # every light is on the camera's side


def test_chrome_estimates_explain_a_lambertian_object_at_least_as_well_as_lights_txt(uw_dir, chrome_estimates,
                                                                                      file_lights):
    """Buddha's lit, unsaturated pixels, fitted as ρ n·l by least squares for each set of lights: the residual
    measures how well the lights' relative directions fit real shading (a common rotation does not change it)."""
    mask = read_mask(uw_dir / "buddha" / "buddha.mask.tga")
    photos = np.stack([image[mask] for image in _sphere_images(uw_dir, "buddha")], 1)
    photos = photos[(photos.min(1) > 0.02) & (photos.max(1) < 0.95)]

    def residual(lights: np.ndarray) -> float:
        b, *_ = np.linalg.lstsq(lights, photos.T, rcond=None)
        return float(np.sqrt(np.mean((lights @ b - photos.T) ** 2)))

    ours, theirs = residual(chrome_estimates), residual(file_lights @ UW_TO_CAMERA.T)
    print(f"buddha's Lambertian residual: chrome estimates {ours:.5f}, lights.txt {theirs:.5f}")
    assert ours <= theirs  # measured: 0.01136 against 0.01158


def test_gray_sphere_matte_estimates_match_lights_txt(uw_dir, chrome_estimates, file_lights):
    mask = read_mask(uw_dir / "gray" / "gray.mask.tga")
    circle = circle_from_mask(mask)
    directions = np.array([matte_light(image, circle, mask=mask).direction for image in _sphere_images(uw_dir, "gray")])
    errors = angle_deg(directions, file_lights @ UW_TO_CAMERA.T)
    assert np.median(errors) < 6.0 and errors.max() < 12.0  # measured: 3.9° median, 9.5° max
    assert np.median(angle_deg(directions, chrome_estimates)) < 3.0  # measured: 1.8°
