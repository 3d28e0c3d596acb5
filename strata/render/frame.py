"""The rendered frame every renderer returns: linear RGB colour and camera depth, so frames of different
techniques compose by depth (a displaced object's hits meet a rasterized object's surface per pixel)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Frame:
    """A rendered image: ``colour`` H×W×3 linear RGB float32 (the background where empty), ``depth`` H×W
    float32 camera z (+inf where empty), ``mask`` H×W bool."""

    colour: np.ndarray
    depth: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        return np.isfinite(self.depth)


def nearest(frames: list[Frame]) -> Frame:
    """Per pixel the colour and depth of the nearest of ``frames`` (all one size); the first frame's colour
    (its background) where all are empty."""
    depth = np.stack([f.depth for f in frames])
    pick = np.argmin(depth, axis=0)
    colour = np.take_along_axis(np.stack([f.colour for f in frames]), pick[None, ..., None], axis=0)[0]
    return Frame(colour, np.take_along_axis(depth, pick[None], axis=0)[0])
