"""The ``strata`` command line: one subcommand per stage, each in its own module here.

Each command module defines ``register(subparsers)``, which adds its parser and sets ``func`` to the
function that runs it. Bad input surfaces as :class:`strata.core.errors.InputError` and becomes one line on
stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from strata import __version__
from strata.core.errors import InputError

# Each entry is a module strata/cli/<name>.py; a new command is one new module and one entry here.
COMMAND_MODULES: tuple[str, ...] = ("demo", "import_capture", "calibrate", "segment", "hull", "relight", "render",
                                    "view", "planar",
                                    "capture", "eval", "track", "edit_tracks", "sfm", "displace")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="strata", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"strata {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"strata.cli.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"strata {args.command}: error: {exc}", file=sys.stderr)
        return 2
