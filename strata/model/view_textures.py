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
    from the object toward each view's camera centre; ``names`` the views' image files."""

    textures: np.ndarray
    weights: np.ndarray
    directions: np.ndarray
    names: tuple[str, ...] = ()

    @property
    def size(self) -> tuple[int, int]:
        return self.textures.shape[1:3]

    def __len__(self) -> int:
        return len(self.textures)

    def flat(self) -> tuple[np.ndarray, np.ndarray]:
        """The flat texture: per-texel weighted mean (H, W, 3) of the views, and where any view saw it (H, W)."""
        total = self.weights.sum(axis=0)
        mean = np.einsum("mhw,mhwc->hwc", self.weights, self.textures) / np.maximum(total, 1e-12)[..., None]
        return mean.astype(np.float32), total > 0
