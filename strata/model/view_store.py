"""Warped views kept out of memory: what the fit reads of each view, one record per view in a scratch file
(thesis §6.1.2's warping, streamed).

:func:`store_views` decodes and warps one photo at a time (:func:`strata.model.texture_warp.warped`) and keeps
of each view only what the exposure estimate and the dynamic texture read: the set of surface texels it sees
(bit-packed, one bit a surface texel) and their linear RGB (12 bytes a seen texel), appended to a
:class:`~strata.core.scratch.Records` file. On the way it sums the photo pixels each texel covers and which
texels any view sees, from which it names the nearest seen texel of each unseen one
(:func:`~strata.model.texture_warp.nearest_seen`). All views together, as
:class:`~strata.model.view_textures.ViewTextures` holds them, take 16 bytes a texel a view (12 MB a view of a
1024² atlas, 270 MB of a 4096² one); the store holds one view at a time.

A :class:`ViewStore` reads back as the in-memory views do (the same methods: ``observed`` for the exposure
estimate, ``divided`` for its gains, ``view``, ``seen`` and ``filled_coverage`` for the fit), to the bit:
view i's texture is zero but at the texels it sees, divided by its gains (float32, like
:meth:`ViewTextures.divided`), and every unseen surface texel borrows its source's colour and mask
(as :func:`~strata.model.view_textures.lend` lends). The weights cos θ are kept only as seen or not: the fit and the
exposure estimate read no more. The flat-texture and VDTM baselines, which blend by weight, take
:func:`~strata.model.texture_warp.warp_views`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from strata.core.camera import Camera
from strata.core.mesh import TriangleMesh
from strata.core.scratch import Records
from strata.model.texture_warp import SurfaceMap, WarpConfig, nearest_seen, texel_faces, view_directions, warped
from strata.model.view_textures import lend


@dataclass(frozen=True, eq=False)
class ViewStore:
    """``records``: per view, the bit-packed seen flags over the surface texels and the colours (n_seen, 3) at
    those it sees; ``texel`` (n,) the surface texels' flat indices in the H×W ``size``; ``lent`` (targets,
    sources) flat indices of the unseen surface texels and of the texels they borrow from; ``directions``,
    ``names``, ``coverage`` as in :class:`~strata.model.view_textures.ViewTextures`; ``seen_texels`` (n,) bool
    the surface texels any view sees; ``gains`` (m, 3) the
    photos' exposure gains, divided out on reading (None: as shot)."""

    records: Records
    texel: np.ndarray
    size: tuple[int, int]
    directions: np.ndarray
    names: tuple[str, ...]
    lent: tuple[np.ndarray, np.ndarray]
    coverage: np.ndarray
    seen_texels: np.ndarray
    gains: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.records)

    @property
    def nbytes(self) -> int:
        """Bytes of the records (in the scratch file)."""
        return self.records.nbytes

    def observed(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """View i as warped: where it sees (n,) bool over the surface texels and its colours (n, 3) there."""
        bits, seen_colours = self.records[i]
        seen = np.unpackbits(bits, count=len(self.texel)).astype(bool)
        colours = np.zeros((len(self.texel), 3), np.float32)
        colours[seen] = seen_colours
        return seen, colours

    def divided(self, gains: np.ndarray) -> ViewStore:
        """The views with view i's colours divided by ``gains[i]`` (3,) when read."""
        return replace(self, gains=np.asarray(gains, np.float32))

    def view(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """View i, divided by its gains and filled: texture (H, W, 3) float32 and where it sees (H, W) bool."""
        h, w = self.size
        bits, seen_colours = self.records[i]
        seen = np.unpackbits(bits, count=len(self.texel)).astype(bool)
        texture = np.zeros((h * w, 3), np.float32)
        mask = np.zeros(h * w, bool)
        texture[self.texel[seen]], mask[self.texel] = seen_colours, seen
        del seen_colours
        if self.gains is not None:
            texture /= self.gains[i]  # in place, as float32 (what ViewTextures.divided computes)
        target, source = self.lent
        texture[target], mask[target] = texture[source], mask[source]
        return texture.reshape(h, w, 3), mask.reshape(h, w)

    def seen(self) -> np.ndarray:
        """(H, W) bool: where any filled view sees (every surface texel, once any view sees one)."""
        h, w = self.size
        seen = np.zeros(h * w, bool)
        seen[self.texel] = self.seen_texels
        return lend(self.lent, seen)[0].reshape(h, w)

    def filled_coverage(self) -> np.ndarray:
        return lend(self.lent, self.coverage)[0]

    def close(self) -> None:
        """Delete the scratch file (the store cannot be read after)."""
        self.records.close()


def store_views(photos: Callable[[int], np.ndarray], silhouettes: Sequence[np.ndarray], cameras: Sequence[Camera],
                mesh: TriangleMesh, size: tuple[int, int], texels_per_unit: float, config: WarpConfig | None = None,
                progress: Callable[[int], object] | None = None, *, surface: SurfaceMap | None = None
                ) -> ViewStore:
    """Warp every view (``photos(i)`` sRGB 8-bit, its silhouette and camera) into the atlas texture, one at a
    time, into a :class:`ViewStore` (the streamed counterpart of
    :func:`~strata.model.texture_warp.warp_views`, ``surface`` as there)."""
    surface = texel_faces(mesh, size) if surface is None else surface
    h, w = size
    records = Records()
    coverage = np.zeros(h * w, np.float64)
    seen_any = np.zeros(len(surface.texel), bool)
    try:
        for colour, weight, area in warped(photos, silhouettes, cameras, mesh, surface, texels_per_unit,
                                           config or WarpConfig(), progress):
            seen = weight > 0
            records.append(np.packbits(seen), colour[seen])
            coverage[surface.texel] += area
            seen_any |= seen
    except BaseException:
        records.close()
        raise
    fill = nearest_seen(seen_any, surface, h * w, 1 / texels_per_unit)
    target = np.flatnonzero(fill >= 0)
    return ViewStore(records, surface.texel, size, view_directions(cameras, mesh), tuple(c.name for c in cameras),
                     (target, fill[target]), coverage.reshape(h, w).astype(np.float32), seen_any)

