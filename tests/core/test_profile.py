"""Stage logs: freed memory goes back to the kernel before a stage, so its peak is its own."""

from __future__ import annotations

import pytest

from strata.core.profile import StageLog, release_freed_memory


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_a_stage_starts_without_what_earlier_work_freed():
    # 64 KiB blocks stay below glibc's mmap threshold, so freeing them leaves the pages in the heap
    blocks = [bytearray(b"x" * (64 << 10)) for _ in range(3000)]
    keep = blocks[::100]  # a few live blocks scattered through the heap: it cannot simply shrink from the top
    del blocks
    before = _rss_mb()
    if not release_freed_memory():
        pytest.skip("no malloc_trim in this C library")
    assert before - _rss_mb() > 100  # of the ~190 MiB freed
    log = StageLog()
    with log.stage("next"):
        pass
    assert log.stages["next"]["peak_mb"] < before
    assert len(keep) == 30
