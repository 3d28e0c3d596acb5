"""Photos warped into a mesh's texture space: one texture per view, with per-texel weights (thesis §6.1.2).

This is what occlusion-aware warping (:mod:`strata.model.texture_warp`) produces and what both the dynamic
texture and the baselines consume: the flat texture is the per-texel weighted mean over the views, and
view-dependent texture mapping blends the views nearest the viewer at render time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class ViewTextures:
    """``textures`` (m, H, W, 3) float32 linear RGB, each view's photo at every texel it sees (0 elsewhere);
    ``weights`` (m, H, W) float32, 0 where a view does not see the texel, else its confidence in (0, 1]
    (larger for views facing the surface); ``directions`` (m, 3) float64 unit vectors in the model's frame
    from the object toward each view's camera centre; ``names`` the views' image files; ``fill_from`` (H·W,)
    int64, for each surface texel that no view sees the texel whose observations it should borrow (−1
    elsewhere), see :meth:`filled`; ``coverage`` (H, W) float32, the photo pixels each texel covers summed over
    the views (None where unknown)."""

    textures: np.ndarray
    weights: np.ndarray
    directions: np.ndarray
    names: tuple[str, ...] = ()
    fill_from: np.ndarray | None = None
    coverage: np.ndarray | None = None

    @property
    def size(self) -> tuple[int, int]:
        return self.textures.shape[1:3]

    def __len__(self) -> int:
        return len(self.textures)

    def filled(self) -> ViewTextures:
        """The views with every never-seen surface texel borrowing, in every view, the colour and weight of the
        texel ``fill_from`` names (the nearest seen surface point in 3D), so fits and blends have no holes."""
        if self.fill_from is None or not (self.fill_from >= 0).any():
            return self
        target = np.flatnonzero(self.fill_from >= 0)
        m, h, w = self.weights.shape
        textures, weights = self.textures.reshape(m, h * w, 3).copy(), self.weights.reshape(m, h * w).copy()
        source = self.fill_from[target]
        textures[:, target], weights[:, target] = textures[:, source], weights[:, source]
        coverage = None
        if self.coverage is not None:
            coverage = self.coverage.reshape(-1).copy()
            coverage[target] = coverage[source]
            coverage = coverage.reshape(h, w)
        return ViewTextures(textures.reshape(m, h, w, 3), weights.reshape(m, h, w), self.directions, self.names,
                            coverage=coverage)

    def flat(self) -> tuple[np.ndarray, np.ndarray]:
        """The flat texture: per-texel weighted mean (H, W, 3) of the views, and where any view saw it (H, W)."""
        total = self.weights.sum(axis=0)
        mean = np.einsum("mhw,mhwc->hwc", self.weights, self.textures) / np.maximum(total, 1e-12)[..., None]
        return mean.astype(np.float32), total > 0
