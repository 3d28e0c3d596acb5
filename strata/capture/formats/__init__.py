"""Capture layouts on disk: the native folder and the importers (Middlebury, NeRF, COLMAP, UW), auto-detected.

Every command that takes a capture calls :func:`load_capture`, so each accepts all four layouts. A folder is
recognised by its camera file, tried in this order (the first match wins, so a nerfstudio folder, which
holds both a ``transforms.json`` and its COLMAP model, reads as NeRF):

* native: ``cameras.json`` and ``images/``;
* NeRF / nerfstudio: a ``transforms*.json``;
* COLMAP: ``cameras.txt`` + ``images.txt`` in the folder, ``sparse/0/`` or ``sparse/``;
* Middlebury: a ``*_par.txt``;
* UW photometric stereo (a fixed camera, lights from ``lights.txt``): ``<name>.<i>.tga`` + ``<name>.mask.tga``;
* RTI (a fixed camera, lights from an RTIBuilder / relight ``.lp``): photos + one ``.lp``.

A file may be given instead of a folder where the folder could hold several camera files: a
``transforms*.json`` (e.g. ``transforms_test.json``), a ``*_par.txt`` or a ``.lp``. Each reader converts its cameras
into Strata's OpenCV convention; its module docstring states how.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from strata.capture.capture import Capture
from strata.capture.formats.colmap import find_model, has_binary_model, read_colmap
from strata.capture.formats.middlebury import PAR_SUFFIX, par_files, read_middlebury
from strata.capture.formats.native import is_native, read_native
from strata.capture.formats.nerf import read_nerf, transforms_files
from strata.capture.formats.rti import LP_SUFFIX, is_rti, read_rti
from strata.capture.formats.uw_psm import is_uw_psm, read_uw_psm
from strata.core.errors import InputError

READERS: dict[str, Callable[[str | os.PathLike], Capture]] = {
    "native": read_native,
    "nerf": read_nerf,
    "colmap": read_colmap,
    "middlebury": read_middlebury,
    "uw_psm": read_uw_psm,
    "rti": read_rti,
}
LOOKED_FOR = ("cameras.json + images/ (native), transforms*.json (NeRF), cameras.txt + images.txt in ., sparse/0 "
              "or sparse (COLMAP), *_par.txt (Middlebury), <name>.<i>.tga + <name>.mask.tga + lights.txt (UW), "
              "photos + one .lp (RTI)")


def detect_layout(path: str | os.PathLike) -> str:
    """The layout of a capture folder (or camera file): "native", "nerf", "colmap", "middlebury", "uw_psm" or
    "rti"."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "path", "no such file or folder")
    if path.is_file():
        if path.name.startswith("transforms") and path.suffix == ".json":
            return "nerf"
        if path.name.endswith(PAR_SUFFIX):
            return "middlebury"
        if path.suffix.lower() == LP_SUFFIX:
            return "rti"
        raise InputError(path, "layout", "expected a capture folder, a transforms*.json, a *_par.txt or a .lp file")
    if is_native(path):
        return "native"
    if transforms_files(path):
        return "nerf"
    if find_model(path) is not None:
        return "colmap"
    if par_files(path):
        return "middlebury"
    if is_uw_psm(path):
        return "uw_psm"
    if is_rti(path):
        return "rti"
    if has_binary_model(path):
        raise InputError(path, "layout", "a binary COLMAP model (cameras.bin) is not read: convert it with "
                         "`colmap model_converter --input_path sparse/0 --output_path sparse/0 --output_type TXT`")
    raise InputError(path, "layout", f"not a capture folder: looked for {LOOKED_FOR}")


def load_capture(path: str | os.PathLike) -> Capture:
    """Read a capture in any supported layout, auto-detected by :func:`detect_layout`."""
    return READERS[detect_layout(path)](path)
