"""Fresh-process measurement for the benchmarks: each run's peak memory is its own.

A child's ``ru_maxrss`` starts at its parent's high-water mark, so a worker resets the kernel's mark
(``/proc/self/clear_refs``) where allowed before it measures; peak memory is ``ru_maxrss`` after the run
minus the RSS just before it.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent


def rss_mb() -> float:
    """Current resident set size of this process, in MiB."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_child(script: str, argv: list[str], mark: str, what: str) -> dict[str, Any]:
    """Run ``script ARGV`` in a fresh interpreter and return the JSON it prints after ``mark``."""
    proc = subprocess.run([sys.executable, str(Path(script).resolve()), *argv], capture_output=True, text=True,
                          cwd=REPO)
    for line in proc.stdout.splitlines():
        if line.startswith(mark):
            return json.loads(line[len(mark):])
    sys.stderr.write(proc.stdout + proc.stderr)
    raise SystemExit(f"{what} failed (exit {proc.returncode})")


def spawn(script: str, spec: dict[str, Any], mark: str, label: str) -> dict[str, Any]:
    """Run one ``script --worker SPEC`` measurement in a fresh interpreter and return its result."""
    return run_child(script, ["--worker", json.dumps(spec)], mark, f"worker {label}")
