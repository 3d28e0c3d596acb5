"""The relief route's appearance (issue 15): the photos resampled through the relief, looked up again at the
capture's own view where its rays hit the displaced surface, give the photos back."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from strata.core.camera import Camera, intrinsics
from strata.model.image_plane import image_plane
from strata.model.relief import photos_through_relief, relief_displacement
from strata.render.displacement_raycast import raycast_displaced
from strata.render.displacement_volume import INTERACTIVE
from strata.render.sampling import sample_bilinear
from strata.render.scene import SceneObject

W, H = 64, 48


def test_the_capture_view_sees_the_photo_through_a_tall_relief():
    """A relief rising to 0.25 D (as the UW buddha's, 150 texels at f = 512) is magnified by up to 4/3 at the
    capture's view, so its texels are sparser than the pixels and every pixel is looked up between texels. With
    bilinear resampling on both sides the round trip kept 22.0 dB of a detailed photo there; the cubic B-spline
    of :func:`photos_through_relief` keeps 24.7 dB (and the flat base gives the photo back, up to rounding)."""
    camera = Camera(intrinsics(float(W), W, H), np.eye(3), np.zeros(3), W, H, "inferred")
    plane = image_plane(camera)
    rows, cols = np.mgrid[0:H, 0:W]
    bump = np.exp(-(((cols - 30.0) / 14) ** 2 + ((rows - 22.0) / 11) ** 2))
    height = (0.25 * plane.depth * bump).astype(np.float32)
    detail = ndimage.gaussian_filter(np.random.default_rng(3).random((H, W, 3)), (0.8, 0.8, 0))
    photo = (0.5 + 2.5 * (detail - detail.mean())).clip(0, 1).astype(np.float32)
    texture = photos_through_relief(photo[None], plane, height)[0]
    dmap = relief_displacement(plane.quad(), height)
    model_camera = SceneObject.displaced(dmap, plane.transform).camera_in_model_frame(camera)[0]
    cast = raycast_displaced(dmap, model_camera, options=INTERACTIVE)
    assert cast.mask.all()
    seen = sample_bilinear(texture, cast.uv.reshape(-1, 2).astype(np.float32)).reshape(H, W, 3)
    raised = bump > 0.3
    flat = bump < 1e-4
    np.testing.assert_allclose(seen[flat], photo[flat], atol=2e-3)
    psnr = -10 * np.log10(np.mean((seen[raised] - photo[raised]) ** 2))
    assert psnr > 23.5
