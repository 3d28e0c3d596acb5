"""What memory can hold: a request whose buffers would not fit is refused before they are allocated.

A command that sizes arrays from its input (an image's header, ``--size``, ``--texture``) estimates the
bytes first and calls :func:`check_fits`, which raises :class:`~strata.core.errors.InputError` with the
bytes needed and available instead of letting numpy fail (or the kernel kill the process) halfway through.
Available memory is the kernel's ``MemAvailable``, lowered by a cgroup memory limit and by the address-space
limit (``ulimit -v``) where those are set.
"""

from __future__ import annotations

import os
import resource

from strata.core.errors import InputError


def size_text(nbytes: float) -> str:
    """``1.5 GiB``-style size."""
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if nbytes < 1024 or unit == "TiB":
            return f"{nbytes:.0f} {unit}" if unit == "bytes" else f"{nbytes:.1f} {unit}"
        nbytes /= 1024
    raise AssertionError("unreachable")


_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_size(text: str) -> int:
    """Bytes from ``2G``, ``1500M``, ``2.5GiB``, ``512MB`` or a plain number of bytes (K, M, G, T are powers of
    1024, with or without ``iB`` or ``B``); ValueError otherwise."""
    t = text.strip().lower().removesuffix("b").removesuffix("i")
    unit = t[-1:] if t[-1:] in _UNITS and t[-1:] else ""
    value = float(t[:len(t) - len(unit)])
    if not value >= 0 or value == float("inf"):
        raise ValueError(f"not a size: {text!r}")
    return int(value * _UNITS[unit])


def _meminfo(key: str) -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _read_int(path: str) -> int | None:
    try:
        with open(path) as f:
            text = f.read().strip()
    except OSError:
        return None
    return int(text) if text.isdecimal() else None


def _vm_size() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def available_bytes() -> int:
    """Bytes this process can still allocate: MemAvailable (or physical memory), less under a cgroup limit or
    an address-space rlimit."""
    candidates = [_meminfo("MemAvailable")]
    if candidates[0] is None:
        try:
            candidates = [os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")]
        except (ValueError, OSError, AttributeError):
            candidates = [1 << 62]
    limit, used = _read_int("/sys/fs/cgroup/memory.max"), _read_int("/sys/fs/cgroup/memory.current")
    if limit is not None and used is not None:
        candidates.append(limit - used)
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        candidates.append(soft - _vm_size())
    return max(0, min(c for c in candidates if c is not None))


def check_fits(nbytes: float, source: object, field: str, what: str) -> None:
    """Raise :class:`InputError` ``(source, field, …)`` unless ``nbytes`` (what ``what`` needs) fits in
    available memory."""
    available = available_bytes()
    if nbytes > available:
        raise InputError(source, field, f"{what} needs {size_text(nbytes)} of memory, more than the "
                         f"{size_text(available)} available")
