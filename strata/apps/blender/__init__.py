"""Strata models in Blender (issue 16, docs/blender.md): the add-on and the headless renders behind ``strata blender``.

The add-on itself is the package folder ``strata_blender/`` beside this file. It runs inside Blender and imports
only bpy, mathutils, numpy and the standard library. This module runs in Strata's own environment: it zips the
add-on and drives renders through a separate Python that has ``bpy`` (the ``bpy`` wheel from PyPI pins its own
numpy, so it lives in ``.venv-blender``, made by ``make blender``, or wherever ``STRATA_BLENDER_PYTHON`` points).
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import zipfile
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path

from strata.core.errors import InputError

ADDON = Path(__file__).resolve().parent / "strata_blender"
ADDON_NAME = ADDON.name
REPOSITORY = Path(__file__).resolve().parents[3]
BPY_VERSION = "5.0.1"  # the pin in blender/requirements.lock
ENGINES = ("eevee", "cycles")
DICING = 0.5  # Cycles' micropolygon size (pixels) for displaced models: docs/blender.md measures 1, 0.5, 0.25
PROGRESS = "strata-progress "
FAILURE = "strata-error "


def addon_files() -> list[Path]:
    """The add-on's files: its Python modules and the extension manifest (no caches)."""
    return sorted(p for p in ADDON.iterdir() if p.is_file() and p.suffix in (".py", ".toml"))


def write_addon_zip(dest: Path) -> None:
    """The installable add-on: ``strata_blender/…`` in a zip, the layout both Blender's legacy add-on installer
    and its extension installer (Blender 4.2+, reading ``blender_manifest.toml``) accept."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in addon_files():
            archive.write(path, f"{ADDON_NAME}/{path.name}")


def blender_python() -> Path:
    """The Python that has bpy: ``$STRATA_BLENDER_PYTHON``, else the repository's ``.venv-blender``."""
    given = os.environ.get("STRATA_BLENDER_PYTHON")
    path = Path(given) if given else REPOSITORY / ".venv-blender" / "bin" / "python"
    if not (path.is_file() and os.access(path, os.X_OK)):
        source = "STRATA_BLENDER_PYTHON" if given else "blender"
        raise InputError(source, "python", f"no Python with bpy at {path}: run `make blender` (makes .venv-blender "
                         f"with bpy {BPY_VERSION}) or set STRATA_BLENDER_PYTHON to such a python")
    return path


def render(model: Path, cameras: Sequence[dict], light: Sequence[float] | None, engine: str, samples: int,
           output: Path, progress: Callable[[str], None] = lambda name: None, dicing: float = DICING) -> None:
    """Render ``cameras`` (cameras.json entries) of ``model`` into the existing folder ``output`` through Blender.

    Runs ``strata_blender/render.py`` in :func:`blender_python` with a job file; ``progress(name)`` is called
    after each picture; ``dicing`` is Cycles' micropolygon size in pixels for a displaced model. A failure
    inside Blender becomes one InputError line with Blender's last error line.
    """
    python = blender_python()
    with tempfile.TemporaryDirectory(prefix="strata-blender-job-") as tmp:
        job = Path(tmp) / "job.json"
        job.write_text(json.dumps({"model": str(Path(model).resolve()), "cameras": list(cameras),
                                   "light": None if light is None else [float(v) for v in light],
                                   "engine": engine, "samples": int(samples), "dicing": float(dicing),
                                   "output": str(Path(output).resolve())}))
        # Blender writes its render statistics to stdout: keep only our lines and the tail for error messages
        tail: deque[str] = deque(maxlen=40)
        proc = subprocess.Popen([str(python), str(ADDON / "render.py"), str(job)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, errors="replace", cwd=tmp)
        try:
            for line in proc.stdout:
                if line.startswith(PROGRESS):
                    progress(line[len(PROGRESS):].split(" ", 1)[1].strip())
                else:
                    tail.append(line.rstrip())
        finally:
            rc = proc.wait()
    if rc != 0:
        ours = [line[len(FAILURE):] for line in tail if line.startswith(FAILURE)]
        errors = [line for line in tail if "Error" in line or "error" in line] or list(tail) or ["no output"]
        if ours:
            raise InputError(model, "blender", ours[-1])
        raise InputError(python, "blender", f"the render failed (exit status {rc}): {errors[-1].strip()}")
