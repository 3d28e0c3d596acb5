"""The rendered frame every renderer returns: linear RGB colour and camera depth, so frames of different
techniques compose by depth (a displaced object's hits meet a rasterized object's surface per pixel)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Frame:
    """A rendered image: ``colour`` H×W×3 linear RGB float32 (the background where empty), ``depth`` H×W
    float32 camera z (+inf where empty), ``mask`` H×W bool; ``normal`` H×W×3 float32 camera-frame unit normals
    turned toward the camera (0 where empty) when they were asked for."""

    colour: np.ndarray
    depth: np.ndarray
    normal: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        return np.isfinite(self.depth)


def nearest(frames: list[Frame]) -> Frame:
    """Per pixel the colour, depth (and normal, when every frame has one) of the nearest of ``frames`` (all one
    size); the first frame's colour (its background) where all are empty."""
    depth = np.stack([f.depth for f in frames])
    pick = np.argmin(depth, axis=0)

    def chosen(planes: list[np.ndarray]) -> np.ndarray:
        return np.take_along_axis(np.stack(planes), pick[None, ..., None], axis=0)[0]

    normal = chosen([f.normal for f in frames]) if all(f.normal is not None for f in frames) else None
    return Frame(chosen([f.colour for f in frames]), np.take_along_axis(depth, pick[None], axis=0)[0], normal)
