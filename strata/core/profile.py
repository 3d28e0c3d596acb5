"""Time and peak memory of the stages of a long job (any layer may use it, like ``errors``).

Peak memory is the process's resident-set high-water mark. Before each stage it is reset through
``/proc/self/clear_refs`` where the kernel allows, so each stage reports its own peak; elsewhere the peak
since the process started (``ru_maxrss``) is reported, an upper bound.

Before that, what earlier stages freed is handed back to the kernel (glibc's ``malloc_trim``, where the C
library has it). glibc keeps freed memory in its arenas, one per thread that allocated (numba's threads each
get one), so without this a stage would carry what the ones before it no longer use: after `strata capture`'s
multi-view stereo the process stayed about 290 MB larger on the dino ring (589 MB, 300 MB trimmed).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import resource
import time
from collections.abc import Iterator
from dataclasses import dataclass, field


@functools.cache
def _libc_trim():
    name = ctypes.util.find_library("c")
    try:
        return None if name is None else ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # no C library by that name, or one without malloc_trim (not glibc)
        return None


def release_freed_memory() -> bool:
    """Hand memory the process has freed back to the kernel (glibc ``malloc_trim(0)``); False where not
    available."""
    trim = _libc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def reset_peak_rss() -> bool:
    """Reset the kernel's RSS high-water mark (so ru_maxrss restarts from now); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _peak_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class StageLog:
    """Per stage name: seconds, peak MB and (when the stage sets it) bytes written or held."""

    stages: dict[str, dict[str, float]] = field(default_factory=dict)

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[dict[str, float]]:
        release_freed_memory()
        reset_peak_rss()
        start = time.perf_counter()
        entry: dict[str, float] = {}
        yield entry
        entry.update(seconds=time.perf_counter() - start, peak_mb=_peak_mb())
        self.stages[name] = entry

    def table(self) -> list[str]:
        lines = [f"  {'stage':12s} {'seconds':>8s} {'peak MB':>8s} {'bytes':>11s}"]
        for name, e in self.stages.items():
            size = f"{int(e['bytes']):11d}" if "bytes" in e else f"{'':11s}"
            lines.append(f"  {name:12s} {e['seconds']:8.2f} {e['peak_mb']:8.0f} {size}")
        return lines
