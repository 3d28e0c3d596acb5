"""A dynamic-textured model: a mesh with UVs and a dynamic texture whose coefficients are looked up by a
direction (thesis ch. 4, §4.4).

The dynamic texture gives, per channel c ∈ {Y, U, V}, a mean t̄_c and basis B_c. Its coefficients, as functions
of one direction d in the model's own frame (the frame of the mesh's positions), are baked into an octahedral
look-up table. ``parameter`` says what d is: the direction toward a distant **light** (relighting) or toward
the **viewer** (view-dependent appearance). The texture for d is t_c(d) = t̄_c + B_c·LUT(d)_c, then YUV → RGB.

The model is stored with the mean and basis images as signed 8-bit planes, each with its own scale and bias.
:meth:`DynamicModel.stored` gives exactly what such storage gives back, so scores, files and renders agree.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from strata.core.mesh import TriangleMesh
from strata.model.direction_lut import DirectionLUT, lookup
from strata.model.dynamic_texture import DynamicTexture, quantize_basis

Parameter = Literal["light", "view"]
PARAMETERS: tuple[Parameter, ...] = ("light", "view")


def channel_planes(texture: DynamicTexture) -> list[np.ndarray]:
    """Per channel, the planes (1 + k, h, w) that are stored: the mean, then the basis images."""
    return [np.concatenate([ch.mean[None], ch.basis]).astype(np.float32) for ch in texture.channels]


@dataclass(frozen=True, eq=False)
class DynamicModel:
    mesh: TriangleMesh  # with uvs
    texture: DynamicTexture
    lut: DirectionLUT | None  # None when every channel has zero basis images
    parameter: Parameter = "light"
    fit: dict | None = None  # how the fit chose its basis and coefficient functions (JSON values), kept in the file

    @property
    def basis_counts(self) -> tuple[int, int, int]:
        return tuple(len(ch.basis) for ch in self.texture.channels)

    def coefficient_table(self, directions: np.ndarray) -> np.ndarray:
        """All channels' coefficients (m, k_Y + k_U + k_V) for model-frame directions (m, 3) (any length > 0)."""
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        return lookup(self.lut, d).astype(np.float32) if self.lut else np.zeros((len(d), 0), np.float32)

    def coefficients(self, direction: np.ndarray) -> list[np.ndarray]:
        """Per-channel coefficients for one model-frame direction."""
        y = self.coefficient_table(direction)[0]
        edges = np.cumsum([0, *self.basis_counts])
        return [y[edges[c]:edges[c + 1]] for c in range(3)]

    def texture_at(self, direction: np.ndarray) -> np.ndarray:
        """The linear RGB texture H×W×3 for one model-frame direction (at texel centres)."""
        return self.texture.reconstruct(self.coefficients(direction))

    def stored(self, in_place: bool = False) -> DynamicModel:
        """The model as its file gives it back: 8-bit planes with per-plane scale and bias, a float16 LUT.
        ``in_place`` writes the planes back into this model's own basis arrays (for a model nothing else holds:
        a 4096² basis is a gigabyte, and a copy would be another)."""
        def back(plane: np.ndarray) -> np.ndarray:  # each plane has its own scale and bias: one at a time
            return quantize_basis(plane.astype(np.float32)[None]).unpack()[0]

        channels = []
        for ch in self.texture.channels:
            basis = ch.basis if in_place and ch.basis.dtype == np.float32 else np.empty(ch.basis.shape, np.float32)
            for j, plane in enumerate(ch.basis):
                basis[j] = back(plane)
            channels.append(replace(ch, mean=back(ch.mean), basis=basis))
        lut = self.lut and replace(self.lut, table=self.lut.table.astype(np.float16).astype(np.float32))
        return replace(self, texture=replace(self.texture, channels=tuple(channels)), lut=lut)

    def nbytes(self) -> int:
        """Bytes of the stored form: 8-bit planes with a float32 scale and bias each, the LUT at float16."""
        planes = sum((1 + len(ch.basis)) * (ch.mean.size + 8) for ch in self.texture.channels)
        return planes + (0 if self.lut is None else 2 * self.lut.table.size)
