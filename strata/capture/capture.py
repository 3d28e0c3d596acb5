"""The capture: photographs with their cameras, and optionally silhouette masks and light directions.

This is what every later stage consumes. Images and masks stay on disk and are decoded on demand, so a
100-view capture costs memory only for the views in use.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import alpha_mask, read_image, read_mask


@dataclass(frozen=True)
class Light:
    """A distant light: unit ``direction`` in camera coordinates, from the surface toward the light."""

    file: str
    direction: np.ndarray
    intensity: float = 1.0


@dataclass
class Capture:
    """Views of one object: image paths with one camera each, optional mask paths and lights.

    ``source`` names the file that supplied the cameras, so errors about counts and fields can point at it.
    """

    images: list[Path]
    cameras: list[Camera]
    masks: list[Path] | None = None
    lights: list[Light] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.images) != len(self.cameras):
            raise InputError(self.source, "cameras",
                             f"{len(self.cameras)} cameras for {len(self.images)} images")
        if not self.images:
            raise InputError(self.source, "images", "the capture has no images")
        if self.masks is not None and len(self.masks) != len(self.images):
            raise InputError(self.source, "masks", f"{len(self.masks)} masks for {len(self.images)} images")
        if self.lights is not None and len(self.lights) != len(self.images):
            raise InputError(self.source, "lights", f"{len(self.lights)} lights for {len(self.images)} images")

    def __len__(self) -> int:
        return len(self.images)

    def image(self, i: int) -> np.ndarray:
        """Decoded image i (uint8 H×W×C), checked against its camera's size."""
        pixels = read_image(self.images[i])
        self._check_size(self.images[i], pixels.shape, "image", i)
        return pixels

    def mask(self, i: int) -> np.ndarray:
        """Silhouette of view i: the mask file if the capture has masks, else the image's alpha channel."""
        if self.masks is not None:
            m = read_mask(self.masks[i])
            self._check_size(self.masks[i], m.shape, "mask", i)
        else:
            m = alpha_mask(self.image(i))
            if m is None:
                raise InputError(self.images[i], "mask",
                                 "no masks/ folder and no alpha channel: run `strata segment` first")
        if not m.any():
            raise InputError(self.masks[i] if self.masks is not None else self.images[i], "mask",
                             "empty: no pixel is marked as object")
        return m

    def all_masks(self) -> list[np.ndarray]:
        return [self.mask(i) for i in range(len(self))]

    @property
    def has_silhouettes(self) -> bool:
        """True when masks can be had without segmentation (mask files, or alpha in the first image)."""
        return self.masks is not None or read_image(self.images[0]).shape[2] == 4

    def _check_size(self, path: Path, shape: tuple[int, ...], what: str, i: int) -> None:
        cam = self.cameras[i]
        if shape[0] != cam.height or shape[1] != cam.width:
            raise InputError(path, what, f"is {shape[1]}×{shape[0]} but its camera says "
                             f"{cam.width}×{cam.height}")

    def subset(self, indices: list[int]) -> Capture:
        pick = lambda seq: None if seq is None else [seq[i] for i in indices]  # noqa: E731
        return Capture(pick(self.images), pick(self.cameras), pick(self.masks), pick(self.lights), self.source)


def with_mask_folder(capture: Capture, folder: Path) -> Capture:
    """The capture with its masks taken from ``folder`` (one file per image stem, as `strata segment` writes)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "--masks", "not a folder")
    masks = []
    for image in capture.images:
        candidates = sorted(folder.glob(image.stem + ".*"))
        if not candidates:
            raise InputError(folder, image.stem, f"no mask for image {image.name}")
        masks.append(candidates[0])
    return Capture(capture.images, capture.cameras, masks, capture.lights, capture.source)
