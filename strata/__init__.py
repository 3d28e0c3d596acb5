"""Strata: photographs of a real object -> a multi-resolution graphics model, rendered in real time.

Data flows one way through the subpackages; each imports only those before it (tests/test_layers.py)::

    core      (camera, images, JSON and typed fields, triangle mesh, CPU rasterizer, errors, safe outputs)
      -> capture   (calibration, capture formats, silhouettes, visual hull, tracking, factorization)
      -> model     (simplification, atlas, warping, dynamic textures, direction tables, displacement baking)
      -> render    (scene, CPU reference, technique registry, GPU techniques, displacement ray casting)
      -> exchange  (the .glb model file and its STRATA_ extensions, mesh files, JSON scenes)
      -> eval | synthetic | apps   (figures of merit; data with known truth; the interactive windows)
      -> cli       (the ``strata`` command)

See docs/architecture.md for the module map.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Mapping

__version__ = "0.1.0"


def _writable_folder(folder: str) -> bool:
    """Whether a file can be created in ``folder`` (made if missing), as numba checks its cache folders."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def numba_cache_dir(package: str, environ: Mapping[str, str]) -> str | None:
    """Where numba's ``cache=True`` kernels should go, or None to leave numba's own choice (``__pycache__``
    beside the sources). None when the user set ``NUMBA_CACHE_DIR`` or the package's ``__pycache__`` is
    writable; else ``$XDG_CACHE_HOME/strata/numba`` (default ``~/.cache/strata/numba``), or a per-user folder
    in the temporary directory when that cannot be made either. A read-only install then still runs."""
    if environ.get("NUMBA_CACHE_DIR") or _writable_folder(os.path.join(package, "__pycache__")):
        return None
    home = environ.get("XDG_CACHE_HOME") or os.path.join(environ.get("HOME") or os.path.expanduser("~"), ".cache")
    user = getattr(os, "getuid", lambda: "user")()
    for candidate in (os.path.join(home, "strata", "numba"),
                      os.path.join(tempfile.gettempdir(), f"strata-{user}", "numba")):
        if _writable_folder(candidate):
            return candidate
    return None


def _use_numba_cache_dir() -> None:
    chosen = numba_cache_dir(os.path.dirname(os.path.abspath(__file__)), os.environ)
    if chosen is not None:
        os.environ["NUMBA_CACHE_DIR"] = chosen
        config = sys.modules.get("numba.core.config")
        if config is not None:  # numba was imported first: it has read its settings already
            config.CACHE_DIR = chosen


_use_numba_cache_dir()
