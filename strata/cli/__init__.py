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

# Each command and the module strata/cli/<module>.py whose ``register`` adds it; a new command is one new module
# and one entry here.
COMMANDS: dict[str, str] = {
    "demo": "demo", "import": "import_capture", "calibrate": "calibrate", "segment": "segment", "hull": "hull",
    "relight": "relight", "render": "render", "view": "view", "planar": "planar", "blender": "blender",
    "scan": "scan", "batch": "batch", "cameras": "cameras", "capture": "capture", "eval": "eval",
    "track": "track", "edit-tracks": "edit_tracks", "sfm": "sfm", "displace": "displace", "relief": "relief",
    "web": "web", "serve": "web",
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command; or, when ``argv``'s first word names one, of that command alone, so that a
    command imports only its own module's libraries (``strata hull`` starts without the renderer's, the
    web viewer's or Dask's)."""
    parser = argparse.ArgumentParser(prog="strata", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"strata {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    named = next((word for word in argv or () if not word.startswith("-")), None)
    for module in [COMMANDS[named]] if named in COMMANDS else dict.fromkeys(COMMANDS.values()):
        importlib.import_module(f"strata.cli.{module}").register(subparsers)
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
        argv = joined_negative_values(sys.argv[1:] if argv is None else argv)
        args = build_parser(argv).parse_args(argv)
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
