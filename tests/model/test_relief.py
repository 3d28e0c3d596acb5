"""The relief route's appearance (issue 15): the relief raised along its pixels' rays, and its texture re-fitted
to the caster's own look-ups, give the photos back at the capture's view."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from strata.core.camera import Camera, intrinsics
from strata.core.errors import InputError
from strata.model.bilinear_fit import fit_bilinear_texture, refit_lookups
from strata.model.image_plane import image_plane
from strata.model.relief import capture_view, projective_displacement
from strata.model.relightable import fit_relightable_report
from strata.render.displacement_raycast import SoftwareTetra
from strata.render.sampling import dynamic_colour, sample_bilinear

W, H = 64, 48


@pytest.fixture(scope="module")
def tall_relief():
    """A relief rising to 0.25 D (as the UW buddha's, 150 texels at f = 512), a detailed photo, and the
    ``software-tetra`` caster's hits at the capture's view."""
    camera = Camera(intrinsics(float(W), W, H), np.eye(3), np.zeros(3), W, H, "inferred")
    plane = image_plane(camera)
    rows, cols = np.mgrid[0:H, 0:W]
    bump = np.exp(-(((cols - 30.0) / 14) ** 2 + ((rows - 22.0) / 11) ** 2))
    height = (0.25 * plane.depth * bump).astype(np.float32)
    detail = ndimage.gaussian_filter(np.random.default_rng(3).random((H, W, 3)), (0.8, 0.8, 0))
    photo = (0.5 + 2.5 * (detail - detail.mean())).clip(0, 1).astype(np.float32)
    dmap = projective_displacement(plane, height)
    cast = SoftwareTetra().cast(dmap, capture_view(plane))
    return plane, bump, photo, dmap, cast


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(-10 * np.log10(np.mean((a - b) ** 2)))


def test_the_capture_view_sees_each_texel_at_its_own_pixel(tall_relief):
    """Raised along its pixel's ray, a texel stays where the photo saw it: the caster's texture coordinates at
    the capture's view are the pixel centres up to its tetrahedra's affine approximation (here 0.47 texel on
    average over the bump, at most 1.0). Raised along +z, as before, the bump was magnified by up to 4/3 and its
    hits lay h / D = 0.25 of their distance from the principal point off their pixels."""
    _, bump, _, dmap, cast = tall_relief
    assert cast.mask.all()
    assert np.allclose(np.linalg.norm(dmap.base.normals, axis=1), 1, atol=1e-6)
    rows, cols = np.mgrid[0:H, 0:W]
    off = np.abs(cast.uv * [W, H] - 0.5 - np.stack([cols, rows], -1)).max(-1)
    assert off[bump < 1e-4].max() < 0.01  # the flat base: at its pixel (APEX moves it by h · 0.001)
    assert off[bump > 0.3].mean() < 0.6 and off.max() < 1.2


def test_the_texture_fitted_to_the_casters_look_ups_gives_the_photo_back(tall_relief):
    """The photo looked up at the caster's hits over the bump: the +z relief's texture resampled by a cubic
    B-spline kept 24.7 dB of it (bilinear: 22.0); the photo least-squares fitted to the hits of the projective
    relief keeps 34.7 dB (41.7 over the whole image; the photo as it is, unfitted, 18.6 dB over the bump)."""
    _, bump, photo, _, cast = tall_relief
    uv = cast.uv.reshape(-1, 2).astype(np.float32)
    raised = bump > 0.3
    fitted = fit_bilinear_texture(uv, photo.reshape(-1, 3), photo)
    seen = sample_bilinear(fitted, uv).reshape(H, W, 3)
    assert psnr(seen[raised], photo[raised]) > 32
    assert psnr(seen, photo) > 39


def test_a_refitted_dynamic_texture_reads_at_the_new_look_ups_what_it_read_at_the_old():
    rng = np.random.default_rng(5)
    lights = np.array([[0, 0, 1], [0.5, 0, 0.87], [0, 0.5, 0.87], [-0.5, 0, 0.87], [0, -0.5, 0.87]], float)
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    base = ndimage.gaussian_filter(rng.random((H, W, 3)), (1, 1, 0))
    images = np.stack([base * (0.3 + d[2]) + 0.2 * d[0] for d in lights]).astype(np.float32)
    model = fit_relightable_report(images, lights, basis="auto")[0]
    rows, cols = np.mgrid[0:H, 0:W]
    reference = np.stack([(cols.ravel() + 0.5) / W, (rows.ravel() + 0.5) / H], 1)
    moved = reference + 0.3 * np.stack([np.sin(rows.ravel() / 5) / W, np.cos(cols.ravel() / 7) / H], 1)
    refitted = refit_lookups(model, reference, moved)
    assert refitted.texture.size == model.texture.size and refitted.lut is model.lut
    coeff = rng.normal(size=(len(moved), sum(model.basis_counts))).astype(np.float32)
    before = dynamic_colour(model, reference.astype(np.float32), coeff)
    after = dynamic_colour(refitted, moved.astype(np.float32), coeff)
    unfitted = dynamic_colour(model, moved.astype(np.float32), coeff)
    assert psnr(after, before) > 40 and psnr(after, before) > psnr(unfitted, before) + 5  # 42.9 dB; unfitted 35.1


def test_bad_reliefs_give_one_clear_error(tall_relief):
    plane = tall_relief[0]
    with pytest.raises(InputError, match="behind the camera"):
        projective_displacement(plane, np.full((H, W), 1.5 * plane.depth, np.float32))
    with pytest.raises(InputError, match="not finite"):
        projective_displacement(plane, np.full((H, W), np.nan, np.float32))
