"""Photos warped into a mesh's texture space: one texture per view, with per-texel weights (thesis §6.1.2).

This is what occlusion-aware warping (:mod:`strata.model.texture_warp`) produces and what both the dynamic
texture and the baselines consume: the flat texture is the per-texel weighted mean over the views, and
view-dependent texture mapping blends the views nearest the viewer at render time.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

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
        target, source = lent_texels(self.fill_from)
        if not len(target):
            return self
        m, h, w = self.weights.shape
        textures, weights = self.textures.reshape(m, h * w, 3).copy(), self.weights.reshape(m, h * w).copy()
        textures[:, target], weights[:, target] = textures[:, source], weights[:, source]
        return ViewTextures(textures.reshape(m, h, w, 3), weights.reshape(m, h, w), self.directions, self.names,
                            coverage=self.filled_coverage())

    # What a fit reads (the same from :class:`~strata.model.view_store.ViewStore`): one view at a time, filled.

    def view(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """View i as :meth:`filled` has it: its texture (H, W, 3) and where it sees (H, W) bool."""
        texture, seen = lend(lent_texels(self.fill_from), self.textures[i], self.weights[i] > 0)
        return texture, seen

    def seen(self) -> np.ndarray:
        """(H, W) bool: where any view of :meth:`filled` sees."""
        return lend(lent_texels(self.fill_from), (self.weights > 0).any(axis=0))[0]

    def filled_coverage(self) -> np.ndarray | None:
        """The coverage of :meth:`filled` (borrowed like the colours), None where unknown."""
        return None if self.coverage is None else lend(lent_texels(self.fill_from), self.coverage)[0]

    def observed(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """View i as warped: where it sees (H·W,) bool and its colours (H·W, 3)."""
        return self.weights[i].reshape(-1) > 0, self.textures[i].reshape(-1, 3)

    def divided(self, gains: np.ndarray) -> ViewTextures:
        """The views with view i's colours divided by ``gains[i]`` (3,) (weights and everything else as they are)."""
        return replace(self, textures=(self.textures / gains[:, None, None, :]).astype(np.float32))

    def flat(self) -> tuple[np.ndarray, np.ndarray]:
        """The flat texture: per-texel weighted mean (H, W, 3) of the views, and where any view saw it (H, W)."""
        total = self.weights.sum(axis=0)
        mean = np.einsum("mhw,mhwc->hwc", self.weights, self.textures) / np.maximum(total, 1e-12)[..., None]
        return mean.astype(np.float32), total > 0


def lent_texels(fill_from: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The flat indices of the texels that borrow (targets) and of those they borrow from (sources)."""
    if fill_from is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    target = np.flatnonzero(fill_from >= 0)
    return target, fill_from[target]


def lend(lent: tuple[np.ndarray, np.ndarray], *planes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Planes (H, W, …) of one view with each target texel of ``lent`` = (targets, sources) (flat indices, as
    :func:`lent_texels` gives them) taking its source's values (copies where anything is lent; the inputs are
    left as they are)."""
    target, source = lent
    if not len(target):
        return planes
    out = []
    for a in planes:
        flat = a.reshape(-1, *a.shape[2:]).copy()
        flat[target] = flat[source]
        out.append(flat.reshape(a.shape))
    return tuple(out)
