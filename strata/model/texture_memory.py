"""What memory the streamed texture stages need, and how ``--memory`` is split among them.

``strata capture`` streams the views (:mod:`strata.model.view_store`) and bounds the fit's stacks
(:func:`~strata.model.dynamic_texture.fit_plan`). The rest is fixed by the sizes: while a view is warped,
its photo's buffers (:data:`PHOTO_BYTES_PER_PIXEL`), a chunk of surface texels in flight
(:data:`~strata.model.texture_warp.WARP_BYTES_PER_TEXEL`), the texel → surface map and per-texel sums
(:data:`SURFACE_BYTES_PER_TEXEL`) and the exposure estimate's sample; while the texture is fitted, one view
and its conversion, the means and the basis being made (:func:`~strata.model.dynamic_texture.fit_bytes`).
The two phases do not overlap, so the larger is what ``--memory`` must hold besides one block of the stacks;
the stacks get the rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.memory import size_text
from strata.model.dynamic_texture import DynamicTextureConfig, FitPlan, fit_bytes, fit_plan
from strata.model.exposure import SAMPLES
from strata.model.texture_warp import WARP_BYTES_PER_TEXEL, WARP_CHUNK

# What the streamed texture stages hold besides the fit's stacks (measured with tracemalloc and the stage peaks on
# lego, 800² photos into a 1008² atlas, and on 40 lego views upscaled to 4000², into 4044×4055): per photo pixel
# while a view is warped (the decoded photo, its linear image and pyramid, the depth raster, the eroded
# silhouette: 26 bytes traced, the decoder's buffers besides) ...
PHOTO_BYTES_PER_PIXEL = 48
# ... and per atlas texel: the compact texel → surface map (21 bytes, 25 while it is rasterized), the coverage
# sums (8), a view's warped colours, weights and areas (20), one view read back dense for the exposure estimate
# (13), and the seen and unseen points the nearest-texel search indexes (32 bytes a surface texel, after warping).
SURFACE_BYTES_PER_TEXEL = 64
# The exposure estimate's sample: per view and sampled texel, its logs (3 float32) and whether it counts.
EXPOSURE_BYTES_PER_SAMPLE = 13


@dataclass(frozen=True)
class TexturePlan:
    """How the streamed texture stages split ``memory``: ``warp_bytes`` while a view is warped, ``fit_bytes``
    the fit holds besides its stacks, ``stack_memory`` what is left for the stacks, and the fit's plan."""

    memory: float
    warp_bytes: int
    fit_bytes: int
    fit: FitPlan

    @property
    def stack_memory(self) -> float:
        return self.memory - self.fit_bytes

    def summary(self) -> str:
        return f"texture: {self.fit.summary()}, within --memory {size_text(self.memory)}"


def texture_plan(memory: float, cameras: Sequence[Camera], size: tuple[int, int], config: DynamicTextureConfig
                 ) -> TexturePlan:
    """The split of ``memory`` bytes for streaming ``cameras``' photos into an H×W atlas and fitting ``config``'s
    dynamic texture to them (:func:`~strata.model.dynamic_texture.fit_plan` for the stacks); an
    :class:`InputError` naming ``--memory`` where it cannot hold one view's warp, or the fit's fixed part and
    one block of its stacks."""
    texels = size[0] * size[1]
    largest = max(cameras, key=lambda c: c.width * c.height)
    pixels = largest.width * largest.height
    warp = (PHOTO_BYTES_PER_PIXEL * pixels + WARP_BYTES_PER_TEXEL * min(texels, WARP_CHUNK)
            + SURFACE_BYTES_PER_TEXEL * texels + EXPOSURE_BYTES_PER_SAMPLE * len(cameras) * min(texels, SAMPLES))
    fixed = fit_bytes(size, config)
    plan = fit_plan(len(cameras), size, config, memory - fixed)
    need = max(warp, fixed + plan.least_bytes)
    if need > memory:
        raise InputError("--memory", "memory", f"{size_text(memory)} cannot hold the texture stages for one view: "
                         f"warping a {largest.width}×{largest.height} photo into {size[1]}×{size[0]} texels and "
                         f"fitting {'/'.join(map(str, config.basis))} basis images there needs at least "
                         f"{size_text(need)} (a smaller --texture needs less)")
    return TexturePlan(memory, warp, fixed, plan)
