"""A relightable texture: a dynamic model whose coefficients are looked up by light direction (ch. 4, §4.4).

For a fixed camera, image space is texture space, and the mesh is one quad of the image's aspect ratio in the
surface frame (x right, y up, z toward the camera). The training images' coefficients, as functions of the
light direction in that frame, are interpolated by a cubic RBF and baked into an octahedral look-up table
over the hemisphere (:mod:`strata.model.dynamic_model`).
"""

from __future__ import annotations

import numpy as np

from strata.core.mesh import TriangleMesh, quad
from strata.model.direction_lut import build_lut, fit
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig, fit_dynamic_texture

LUT_RESOLUTION = 32


def image_quad(size: tuple[int, int]) -> TriangleMesh:
    """The quad of an H×W image, its longer side 1 unit long."""
    h, w = size
    return quad(w / max(w, h), h / max(w, h))


def fit_relightable(images: np.ndarray, lights: np.ndarray, config: DynamicTextureConfig | None = None,
                    lut_resolution: int = LUT_RESOLUTION) -> DynamicModel:
    """Fit to linear RGB ``images`` (m, H, W, 3) lit from surface-frame ``lights`` (m, 3)."""
    texture = fit_dynamic_texture(lambda i: images[i], len(images), config)
    coefficients = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    lut = build_lut(fit(lights, coefficients), lut_resolution, "hemisphere") if coefficients.shape[1] else None
    return DynamicModel(image_quad(texture.size), texture, lut, "light")
