"""Reading images and masks with errors that name the file.

Images are returned as they are stored (sRGB-encoded uint8, H×W×C with C in 1, 3, 4); conversion to linear
light happens where fitting needs it. A mask is a boolean H×W array, True on the object: a mask file marks
the object with 255 (any value ≥ 128 counts), an image's alpha channel with alpha ≥ 128.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from strata.core.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tga", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode the whole image (so truncated files fail here, not later) as uint8 H×W×C."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "image", "file not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                im.load()
                if im.mode in ("I;16", "I;16B", "I"):
                    arr = (np.asarray(im, dtype=np.float64) / 257.0).round().astype(np.uint8)
                elif im.mode not in ("L", "RGB", "RGBA"):
                    arr = np.asarray(im.convert("RGBA" if "A" in im.getbands() else "RGB"))
                else:
                    arr = np.asarray(im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombWarning) as exc:
        raise InputError(path, "image", f"unreadable or truncated ({exc})") from None
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return np.ascontiguousarray(arr, dtype=np.uint8)


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from an image's header, without decoding its pixels."""
    if not path.is_file():
        raise InputError(path, "image", "file not found")
    try:
        with Image.open(path) as im:
            return im.size
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError(path, "image", f"unreadable ({exc})") from None


def mask_from_pixels(pixels: np.ndarray) -> np.ndarray:
    """Object mask from a mask image: the first channel ≥ 128."""
    return pixels[:, :, 0] >= 128


def alpha_mask(pixels: np.ndarray) -> np.ndarray | None:
    """Object mask from the alpha channel of an RGBA image, or None when there is no alpha channel."""
    if pixels.shape[2] != 4:
        return None
    return pixels[:, :, 3] >= 128


def read_mask(path: str | os.PathLike) -> np.ndarray:
    return mask_from_pixels(read_image(path))


def write_png(path: str | os.PathLike, pixels: np.ndarray) -> None:
    """Write uint8 (H×W or H×W×C) or boolean (as 0/255) pixels to a PNG."""
    pixels = np.asarray(pixels)
    if pixels.dtype == bool:
        pixels = pixels.astype(np.uint8) * 255
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        pixels = pixels[:, :, 0]
    Image.fromarray(np.ascontiguousarray(pixels)).save(path, format="PNG")


def list_images(folder: str | os.PathLike) -> list[Path]:
    """Image files in a folder, sorted by name."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
