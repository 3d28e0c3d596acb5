"""The Middlebury multi-view stereo layout: the photos and one ``<name>_par.txt`` in a single folder.

The ``_par.txt`` file's first line is the number of views n; each of the next n lines is ::

    imgname k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3

and the view's projection is P = K [R | t] with the image origin at the top left, x to the right and y down.
That is Strata's camera (x_c = R X + t, u ~ K x_c) as it stands, so K, R and t are taken unchanged. The data
set does not say where within a pixel its origin lies; we read its pixel coordinates as ours (pixel centres
at integers), i.e. no half-pixel shift, which is below the accuracy of its calibration anyway. Image sizes
come from the image headers. The layout has no masks (the dino and temple sets have dark backgrounds and
get theirs from segmentation), so the capture's ``masks`` is None.

A camera file may list views whose image is not in the folder: the full dino and temple files list all 363
(312) views, and a copy of the set often holds only some of the images. The capture is the listed views whose
image is present, and a :class:`MissingImagesWarning` says how many were listed without one (the command line
prints it as one line). An image in the folder that the file does not list is still an error, and so is a
file none of whose images is present.

Errors name the file and ``line N (imgname).FIELD``, N counting the file's lines from 1 (the count line is
line 1), FIELD one of ``K``, ``R``, ``t``, ``imgname``.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from strata.capture.capture import Capture
from strata.capture.formats.native import check_one_to_one, the_one_file
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import image_size

PAR_SUFFIX = "_par.txt"
_FIELDS = (("K", slice(1, 10), (3, 3)), ("R", slice(10, 19), (3, 3)), ("t", slice(19, 22), (3,)))


class MissingImagesWarning(UserWarning):
    """Some views of the camera file have no image in the folder; they were left out."""


def par_files(folder: Path) -> list[Path]:
    """The ``*_par.txt`` files in a folder, sorted by name."""
    return sorted(p for p in folder.glob("*" + PAR_SUFFIX) if p.is_file())


def find_par_file(path: Path) -> Path:
    """``path`` itself if it is a file, else the one ``*_par.txt`` in the folder ``path``."""
    return the_one_file(path, par_files(path), "*" + PAR_SUFFIX, "Middlebury camera file")


def read_middlebury(path: str | os.PathLike) -> Capture:
    """Read a Middlebury folder (or its ``_par.txt`` file) into a :class:`Capture` without masks."""
    par = find_par_file(Path(path))
    folder = par.parent
    try:
        text = par.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(par, "file", f"unreadable ({exc})") from None
    lines = [(n, line.split()) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines:
        raise InputError(par, "line 1 (count)", "the file is empty")
    count_line, count_tokens = lines[0]
    if len(count_tokens) != 1 or not count_tokens[0].isdecimal():
        raise InputError(par, f"line {count_line} (count)",
                         f"expected the number of views, got {' '.join(count_tokens)!r}")
    count = int(count_tokens[0])
    if count != len(lines) - 1:
        raise InputError(par, f"line {count_line} (count)", f"says {count} views but {len(lines) - 1} lines follow")
    images, cameras, missing = [], [], []
    for n, tokens in lines[1:]:
        if len(tokens) != 22:
            raise InputError(par, f"line {n}", f"expected an image name and 21 numbers (K, R, t), got {len(tokens)} "
                             "fields")
        where = f"line {n} ({tokens[0]})"
        arrays = {}
        for key, columns, shape in _FIELDS:
            try:
                arrays[key] = np.array([float(v) for v in tokens[columns]]).reshape(shape)
            except ValueError as exc:
                raise InputError(par, f"{where}.{key}", f"not a number ({exc})") from None
        image = folder / tokens[0]
        if not image.is_file():
            missing.append((where, tokens[0]))
            continue
        width, height = image_size(image)
        camera = Camera(arrays["K"], arrays["R"], arrays["t"], width, height, where).validated(str(par))
        images.append(image)
        cameras.append(camera.with_name(image.name))
    if not images:
        field = f"{missing[0][0]}.imgname" if missing else f"line {count_line} (count)"
        raise InputError(par, field, f"none of the {count} listed images is in {folder}")
    check_one_to_one(folder, images, par)
    if missing:
        shown = ", ".join(name for _, name in missing[:2]) + (", …" if len(missing) > 2 else "")
        warnings.warn(f"{par}: {len(missing)} of the {count} listed views have no image in the folder ({shown}); "
                      f"reading the {len(images)} present", MissingImagesWarning, stacklevel=2)
    return Capture(images, cameras, None, None, str(par))
