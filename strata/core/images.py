"""Reading images and masks with errors that name the file.

Images are returned as they are stored (sRGB-encoded uint8, H×W×C with C in 1, 3, 4); conversion to linear
light happens where fitting needs it. A mask is a boolean H×W array, True on the object: a mask file marks
the object with 255 (any value ≥ 128 counts), an image's alpha channel with alpha ≥ 128.
"""

from __future__ import annotations

import contextlib
import os
import struct
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from strata.core.errors import InputError
from strata.core.memory import check_fits

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tga", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")


# Pillow's decompression-bomb bound (about 89 million pixels, 358 MB as RGBA): larger images are refused
MAX_PIXELS = Image.MAX_IMAGE_PIXELS or 89_478_485
DECODE_BYTES_PER_PIXEL = 12  # Pillow's decoded copy, numpy's (float64 for 16-bit images) and the uint8 result


@contextlib.contextmanager
def _opened(path: Path, what: str) -> Iterator[Image.Image]:
    """The image file opened (header read, pixels not decoded) after its declared size is checked against
    :data:`MAX_PIXELS` and available memory; unreadable files become :class:`InputError`."""
    if not path.is_file():
        raise InputError(path, "image", "file not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked below
            try:
                im = Image.open(path)
            except Image.DecompressionBombError:  # more than twice Pillow's bound: refused before the size is known
                size = _declared_size(path)
                if size is not None:
                    check_image_size(size, path, "image")
                raise InputError(path, "image", f"its header declares more than {2 * MAX_PIXELS} pixels, more "
                                 f"than the {MAX_PIXELS} an image may have") from None
            with im:
                check_image_size(im.size, path, "image")
                yield im
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, struct.error) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(path, "image", f"{what} ({exc})") from None


def check_image_size(size: tuple[int, int], source: object, field: str) -> None:
    """Refuse an image of ``size`` = (width, height) with more than :data:`MAX_PIXELS` pixels, or one whose
    decoding would not fit in memory, before it is decoded."""
    w, h = size
    if w * h > MAX_PIXELS:
        raise InputError(source, field, f"its header declares {_pixels_text(size)}, more than the {MAX_PIXELS} "
                         "pixels an image may have")
    check_fits(w * h * DECODE_BYTES_PER_PIXEL, source, field, f"decoding its {w}×{h} pixels")


def _declared_size(path: Path) -> tuple[int, int] | None:
    """The size in an image's header, read by its format's Pillow plugin directly (``Image.open`` refuses
    a very large image before it tells the size); None when that fails."""
    fmt = Image.registered_extensions().get(path.suffix.lower())
    try:
        with Image.OPEN[fmt][0](str(path)) as im:
            return im.size
    except Exception:  # only for the message: any failure means "size unknown"
        return None


def _pixels_text(size: tuple[int, int]) -> str:
    return f"{size[0]}×{size[1]} = {size[0] * size[1]} pixels"


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode the whole image (so truncated files fail here, not later) as uint8 H×W×C."""
    path = Path(path)
    with _opened(path, "unreadable or truncated") as im:
        im.load()
        if im.mode in ("I;16", "I;16B", "I"):
            arr = (np.asarray(im, dtype=np.float64) / 257.0).round().astype(np.uint8)
        elif im.mode not in ("L", "RGB", "RGBA"):
            arr = np.asarray(im.convert("RGBA" if "A" in im.getbands() else "RGB"))
        else:
            arr = np.asarray(im)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return np.ascontiguousarray(arr, dtype=np.uint8)


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from an image's header, without decoding its pixels."""
    with _opened(Path(path), "unreadable") as im:
        return im.size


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
