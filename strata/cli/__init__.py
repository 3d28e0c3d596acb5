"""The ``strata`` command line: one subcommand per stage, each in its own module here.

Each command module defines ``register(subparsers)``, which adds its parser and sets ``func`` to the
function that runs it. Bad input surfaces as :class:`strata.core.errors.InputError` and becomes one line on
stderr and exit status 2; Ctrl-C becomes ``strata: interrupted`` and exit status 130. A command that writes
adds ``--overwrite`` and plans its outputs first (:mod:`strata.cli.outputs`, :mod:`strata.core.outputs`).
"""

from __future__ import annotations

import argparse
import contextvars
import importlib
import re
import sys
import warnings

from strata import __version__
from strata.core.errors import InputError

# Each entry is a module strata/cli/<name>.py; a new command is one new module and one entry here.
COMMAND_MODULES: tuple[str, ...] = ("demo", "import_capture", "calibrate", "segment", "hull", "relight", "render",
                                    "view", "planar", "blender", "scan", "batch", "cameras",
                                    "capture", "eval", "track", "edit_tracks", "sfm", "displace", "relief", "web")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="strata", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"strata {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"strata.cli.{name}").register(subparsers)
    return parser


# A value such as -0.35,0.9,-0.2 (a vector with a leading minus): argparse takes any word starting with "-" that
# is not one plain negative number for an option, and then says the option before it "expected one argument".
NEGATIVE_LIST = re.compile(r"^-[\d.][\w.+-]*(,[\w.+-]*)+$")


def joined_negative_values(argv: list[str]) -> list[str]:
    """``--opt -1,2,3`` → ``--opt=-1,2,3``, so comma-separated values may start with a minus sign."""
    out: list[str] = []
    for word in argv:
        if out and NEGATIVE_LIST.match(word) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={word}"
        else:
            out.append(word)
    return out


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(joined_negative_values(sys.argv[1:] if argv is None else argv))
        try:
            with warnings.catch_warnings():  # a warning (e.g. views listed without an image) is one line too
                warnings.simplefilter("default", UserWarning)  # once per place per run
                warnings.showwarning = lambda message, *_, **__: print(f"strata {args.command}: warning: {message}",
                                                                       file=sys.stderr)
                # A fresh context per run: the output plan a command makes ends with it.
                return int(contextvars.copy_context().run(args.func, args) or 0)
        except InputError as exc:
            print(f"strata {args.command}: error: {exc}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:  # partial outputs were removed on the way out (atomic_path's finally)
        print("strata: interrupted", file=sys.stderr)
        return 130
