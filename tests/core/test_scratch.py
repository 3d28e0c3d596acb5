"""Scratch files: records and column blocks read back as written; sizes as ``--memory`` takes them."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.memory import parse_size
from strata.core.scratch import Records, ScratchMatrix


def test_records_read_back_as_appended():
    records = Records()
    rng = np.random.default_rng(0)
    written = [(np.packbits(rng.random(n) > 0.5), rng.random((n, 3)).astype(np.float32)) for n in (0, 7, 1000)]
    for bits, colours in written:
        records.append(bits, colours)
    assert len(records) == 3 and records.nbytes == sum(b.nbytes + c.nbytes for b, c in written)
    for i in (2, 0, 1):  # in any order
        for got, want in zip(records[i], written[i], strict=True):
            assert got.dtype == want.dtype and np.array_equal(got, want)
    records.close()


def test_a_scratch_matrix_is_read_and_rewritten_in_column_blocks():
    rng = np.random.default_rng(1)
    a = rng.random((5, 23)).astype(np.float32)
    matrix = ScratchMatrix(5, 23, block=8)
    for r in range(5):
        matrix[r] = a[r]
    starts = []
    for start, block in matrix.blocks(write=True):
        starts.append((start, block.shape[1]))
        assert np.array_equal(block, a[:, start:start + block.shape[1]])
        block *= 2  # written back before the next block is read
    assert starts == [(0, 8), (8, 8), (16, 7)]
    assert np.array_equal(matrix.read(0, 23), 2 * a)
    with pytest.raises(ValueError):
        matrix[0] = a[0, :5]
    matrix.close()


@pytest.mark.parametrize(("text", "size"), [("2G", 2 << 30), ("1500M", 1500 << 20), ("2.5GiB", 5 << 29),
                                            ("512mb", 512 << 20), ("4096", 4096), ("64k", 64 << 10)])
def test_sizes_are_read_in_powers_of_1024(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["", "G", "-1G", "two", "inf", "nan", "1X"])
def test_what_is_not_a_size_is_refused(text):
    with pytest.raises(ValueError):
        parse_size(text)
