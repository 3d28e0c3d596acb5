"""A relightable texture: a dynamic texture whose coefficients are looked up by light direction (ch. 4, §4.4).

For a fixed camera, image space is texture space. The dynamic texture gives mean t̄_c and basis B_c per channel
c ∈ {Y, U, V} and, for each training image i, coefficients y_{c,i}. The coefficients, as functions of the
light direction l (in the surface frame: x right, y up, z toward the camera), are interpolated by a cubic
RBF and baked into an octahedral look-up table over the hemisphere. A render for light l is
t_c(l) = t̄_c + B_c·LUT(l)_c, then YUV → RGB.

The model is stored with the mean and basis images as signed 8-bit planes, each with its own scale and bias.
:meth:`Relightable.stored` gives exactly what such storage gives back, so scores and files agree.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from strata.model.direction_lut import DirectionLUT, build_lut, fit, lookup
from strata.model.dynamic_texture import DynamicTexture, DynamicTextureConfig, fit_dynamic_texture, quantize_basis

LUT_RESOLUTION = 32


def channel_planes(texture: DynamicTexture) -> list[np.ndarray]:
    """Per channel, the planes (1 + k, h, w) that are stored: the mean, then the basis images."""
    return [np.concatenate([ch.mean[None], ch.basis]).astype(np.float32) for ch in texture.channels]


@dataclass(frozen=True)
class Relightable:
    texture: DynamicTexture
    lut: DirectionLUT | None  # None when every channel has zero basis images

    @property
    def basis_counts(self) -> tuple[int, int, int]:
        return tuple(len(ch.basis) for ch in self.texture.channels)

    def coefficients(self, light: np.ndarray) -> list[np.ndarray]:
        """Per-channel coefficients for one surface-frame light direction."""
        y = lookup(self.lut, np.asarray(light, dtype=np.float64).reshape(1, 3))[0] if self.lut else np.zeros(0)
        edges = np.cumsum([0, *self.basis_counts])
        return [y[edges[c]:edges[c + 1]] for c in range(3)]

    def render(self, light: np.ndarray) -> np.ndarray:
        """Linear RGB H×W×3 under a distant light from surface-frame direction ``light``."""
        return self.texture.reconstruct(self.coefficients(light))

    def stored(self) -> Relightable:
        """The model as its file gives it back: 8-bit planes with per-plane scale and bias, a float16 LUT."""
        channels = []
        for ch, planes in zip(self.texture.channels, channel_planes(self.texture), strict=True):
            back = quantize_basis(planes).unpack()
            channels.append(replace(ch, mean=back[0], basis=back[1:]))
        lut = self.lut and replace(self.lut, table=self.lut.table.astype(np.float16).astype(np.float32))
        return replace(self, texture=replace(self.texture, channels=tuple(channels)), lut=lut)

    def nbytes(self) -> int:
        """Bytes of the stored form: 8-bit planes with a float32 scale and bias each, the LUT at float16."""
        planes = sum(len(p) * (p[0].size + 8) for p in channel_planes(self.texture))
        return planes + (0 if self.lut is None else 2 * self.lut.table.size)


def fit_relightable(images: np.ndarray, lights: np.ndarray, config: DynamicTextureConfig | None = None,
                    lut_resolution: int = LUT_RESOLUTION) -> Relightable:
    """Fit to linear RGB ``images`` (m, H, W, 3) lit from surface-frame ``lights`` (m, 3)."""
    texture = fit_dynamic_texture(lambda i: images[i], len(images), config)
    coefficients = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    lut = build_lut(fit(lights, coefficients), lut_resolution, "hemisphere") if coefficients.shape[1] else None
    return Relightable(texture, lut)
