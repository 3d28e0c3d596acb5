"""The ``--overwrite`` option every writing command shares, and planning a command's outputs from its args.

The rules are :mod:`strata.core.outputs`'s: a command calls :func:`plan` first thing in its ``run()``, so a
refused output costs nothing, and writes through :func:`strata.core.outputs.atomic_path`.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterable
from pathlib import Path

from strata.core.outputs import FILE, FOLDER, Output, OutputPlan, plan_outputs

__all__ = ["FILE", "FOLDER", "Output", "add_overwrite_option", "capture_inputs", "command_name", "plan"]


def add_overwrite_option(parser: argparse.ArgumentParser) -> None:
    """``--overwrite`` (``--force`` is kept as a hidden alias for older scripts)."""
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing output that an earlier run of this command wrote (never "
                             "anything else: not your files, not an input)")
    parser.add_argument("--force", dest="overwrite", action="store_true", help=argparse.SUPPRESS)


def command_name(args: argparse.Namespace) -> str:
    """``render``, ``relight render``, ``planar make``: the command as the user typed it."""
    return " ".join(str(part) for part in (getattr(args, "command", None), getattr(args, "action", None)) if part)


def capture_inputs(path: str | os.PathLike | None) -> list[Path]:
    """A capture given as a folder, or as a camera file inside its folder: the folder is the input too."""
    if path is None:
        return []
    path = Path(path)
    return [path, path.parent] if path.is_file() else [path]


def plan(args: argparse.Namespace, outputs: Iterable[Output], inputs: Iterable[str | os.PathLike | None] = ()
         ) -> OutputPlan:
    """Check the command's outputs (see :func:`strata.core.outputs.plan_outputs`) before any work."""
    return plan_outputs(command_name(args), outputs, inputs, bool(getattr(args, "overwrite", False)))
