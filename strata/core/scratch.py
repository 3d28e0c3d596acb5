"""Scratch space for data larger than memory may hold: records and matrices that live in an anonymous temporary
file (in ``TMPDIR``, deleted when closed or when the process ends) instead of in memory.

Reads and writes go through ``os.preadv`` / ``os.pwrite`` into and from numpy buffers, never through a memory
map: a mapped file's pages count in the process's resident set as soon as they are touched, so a map would
bring back the very peak the scratch file is there to avoid.

* :class:`Records`: arrays appended a record at a time and read back by index.
* :class:`ScratchMatrix`: an m×n float32 matrix stored row-major, written a row at a time and read or
  rewritten in blocks of columns (``block`` columns each: m·block·4 bytes in memory at once).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator

import numpy as np


def _bytes(buffer: np.ndarray) -> memoryview:
    """The bytes of a C-contiguous array (a row of a column slice is one), writable when the array is."""
    if not buffer.flags.c_contiguous:
        raise ValueError("scratch I/O needs a contiguous buffer")
    return memoryview(buffer.reshape(-1).view(np.uint8))


def _pread_into(fd: int, buffer: np.ndarray, offset: int) -> None:
    view = _bytes(buffer)
    done = 0
    while done < len(view):
        n = os.preadv(fd, [view[done:]], offset + done)
        if n <= 0:
            raise OSError(f"scratch file: short read at byte {offset + done}")
        done += n


def _pwrite(fd: int, buffer: np.ndarray, offset: int) -> None:
    view = _bytes(np.ascontiguousarray(buffer))
    done = 0
    while done < len(view):
        done += os.pwrite(fd, view[done:], offset + done)


class Records:
    """Records of numpy arrays in an anonymous temporary file, appended in order and read back by index."""

    def __init__(self) -> None:
        self.nbytes = 0
        self._index: list[tuple[tuple[int, np.dtype, tuple[int, ...]], ...]] = []
        self._file = tempfile.TemporaryFile(prefix="strata-")

    def __len__(self) -> int:
        return len(self._index)

    def append(self, *arrays: np.ndarray) -> None:
        entry = []
        for a in arrays:
            _pwrite(self._file.fileno(), a, self.nbytes)
            entry.append((self.nbytes, a.dtype, a.shape))
            self.nbytes += a.nbytes
        self._index.append(tuple(entry))

    def __getitem__(self, i: int) -> tuple[np.ndarray, ...]:
        out = []
        for offset, dtype, shape in self._index[i]:
            a = np.empty(shape, dtype)
            _pread_into(self._file.fileno(), a, offset)
            out.append(a)
        return tuple(out)

    def close(self) -> None:
        self._file.close()


class ScratchMatrix:
    """An m×n float32 matrix in an anonymous temporary file, row-major, read and written ``block`` columns at a
    time (the last block may be narrower)."""

    def __init__(self, rows: int, cols: int, block: int) -> None:
        self.shape = (rows, cols)
        self.block = max(1, min(block, cols))
        self._file = tempfile.TemporaryFile(prefix="strata-")
        self._file.truncate(rows * cols * 4)

    @property
    def nbytes(self) -> int:
        return self.shape[0] * self.shape[1] * 4

    def __setitem__(self, row: int, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if values.shape != (self.shape[1],):
            raise ValueError(f"row of {values.size} values for a matrix of {self.shape[1]} columns")
        _pwrite(self._file.fileno(), values, row * self.shape[1] * 4)

    def read(self, start: int, stop: int, out: np.ndarray | None = None) -> np.ndarray:
        """Columns [start, stop) of every row, (m, stop − start) float32 (into ``out`` where given)."""
        m, n = self.shape
        out = np.empty((m, stop - start), np.float32) if out is None else out
        for r in range(m):
            _pread_into(self._file.fileno(), out[r], (r * n + start) * 4)
        return out

    def write(self, start: int, block: np.ndarray) -> None:
        """Columns [start, start + block's width) of every row from ``block`` (m, width)."""
        m, n = self.shape
        for r in range(m):
            _pwrite(self._file.fileno(), block[r].astype(np.float32, copy=False), (r * n + start) * 4)

    def blocks(self, write: bool = False) -> Iterator[tuple[int, np.ndarray]]:
        """(start, columns) over every block in order, each read into the same buffer (so one block's bytes are
        in memory however many blocks there are: a caller keeps nothing of a block past its turn); with
        ``write``, each block as the caller left it is written back before the next is read."""
        m, n = self.shape
        buffer = np.empty((m, self.block), np.float32)
        for start in range(0, n, self.block):
            block = self.read(start, min(start + self.block, n), buffer[:, :min(self.block, n - start)])
            yield start, block
            if write:
                self.write(start, block)

    def close(self) -> None:
        self._file.close()
