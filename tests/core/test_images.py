"""Image reading: a header that declares more pixels than memory can hold is refused before decoding."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from strata.core import memory
from strata.core.errors import InputError
from strata.core.images import MAX_PIXELS, image_size, read_image, write_png


def png_header_only(path, width: int, height: int):
    """A PNG whose header declares width × height pixels, with almost no pixel data."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("side", [50_000, 12_000])  # beyond twice Pillow's bound, and between its two bounds
@pytest.mark.parametrize("read", [read_image, image_size])
def test_a_huge_header_is_refused_with_its_size(tmp_path, side, read):
    path = png_header_only(tmp_path / "big.png", side, side)
    with pytest.raises(InputError) as err:
        read(path)
    assert (err.value.source, err.value.field) == (str(path), "image")
    assert f"{side}×{side} = {side * side} pixels, more than the {MAX_PIXELS}" in err.value.message


def test_an_image_memory_cannot_hold_is_refused_with_the_bytes(tmp_path, monkeypatch):
    path = tmp_path / "small.png"
    write_png(path, np.zeros((100, 100, 3), np.uint8))
    assert read_image(path).shape == (100, 100, 3)
    monkeypatch.setattr(memory, "available_bytes", lambda: 50_000)
    with pytest.raises(InputError, match=r"decoding its 100×100 pixels needs 117\.2 KiB of memory, more than the "
                                         r"48\.8 KiB available"):
        read_image(path)
