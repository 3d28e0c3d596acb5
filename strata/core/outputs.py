"""Outputs that never destroy what they did not create: planning, atomic writes and output markers.

A command plans its outputs at the start of its ``run()``, before reading or computing anything
(:func:`plan_outputs`), and refuses with one :class:`~strata.core.errors.InputError` naming the path and the
option when an output

- equals, holds or lies inside one of its inputs (paths compared after resolving links), or is or holds the
  current folder;
- exists as the other kind of thing (a folder where a file goes, or a file where a folder goes), or as a
  link or a special file: never replaced, even with ``--overwrite``;
- exists as a file, or as a folder that is not empty, and ``--overwrite`` is not given;
- with ``--overwrite``, is a folder that an earlier run of the same command did not write: one without the
  marker :data:`MARKER`, one whose marker names another command, or one holding entries the marker does not
  list (files the user added are never deleted);
- cannot be written: the nearest existing folder above it is a file, or creating a file there fails.

Every output is then written by :func:`atomic_path`: under a temporary name beside the destination, renamed
into place only when complete, and removed on failure or Ctrl-C (the context manager's ``finally``), so a
failed command leaves nothing behind. A folder output gets the marker, listing what it holds and the
command that wrote it, so that a later ``--overwrite`` can tell strata's output from the user's files.
Without a plan (library use), :func:`atomic_path` replaces an existing file, and an existing folder only when
it is empty or marked and holds nothing else; anything else is refused.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from strata.core.errors import InputError
from strata.core.jsonio import read_json

MARKER = ".strata-output.json"
FILE, FOLDER = "file", "folder"

PathLike = str | os.PathLike


@dataclass(frozen=True)
class Output:
    """One thing a command writes: ``kind`` is :data:`FILE` or :data:`FOLDER`; ``option`` names it in errors.

    ``replaceable`` lets an existing regular file be replaced without ``--overwrite`` (screenshots, which a
    window saves again and again); every other rule still holds.
    """

    path: Path
    kind: str = FILE
    option: str = "-o"
    replaceable: bool = False


@dataclass(frozen=True)
class OutputPlan:
    """The checked outputs of one command run (``command`` is what markers record, e.g. ``relight render``)."""

    command: str
    outputs: tuple[Output, ...]
    overwrite: bool


_PLAN: contextvars.ContextVar[OutputPlan | None] = contextvars.ContextVar("strata_output_plan", default=None)


def current_plan() -> OutputPlan | None:
    return _PLAN.get()


def _resolved(path: PathLike) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve()


def _kind_of(path: Path) -> str | None:
    """FILE, FOLDER, 'link', 'special' or None (absent), without following a link at ``path``."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return None
    if stat.S_ISLNK(mode):
        return "link"
    if stat.S_ISDIR(mode):
        return FOLDER
    if stat.S_ISREG(mode):
        return FILE
    return "special"


def _entries(folder: Path) -> set[str]:
    """Every file and folder under ``folder`` as a relative POSIX path, the marker left out."""
    found = set()
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for name in (*dirs, *files):
            found.add((rel / name).as_posix())
    found.discard(MARKER)
    return found


def read_marker(folder: PathLike) -> dict | None:
    """The marker of a folder strata wrote (``command``, ``entries``), or None."""
    try:
        doc = read_json(Path(folder) / MARKER)
    except InputError:  # missing, unreadable, not JSON or nested too deeply: not a marker
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("entries"), list):
        return None
    return doc


def write_marker(folder: PathLike, command: str | None) -> None:
    """Record that ``command`` wrote everything now in ``folder``."""
    from strata import __version__

    folder = Path(folder)
    doc = {"written_by": "strata", "version": __version__, "command": command,
           "entries": sorted(_entries(folder))}
    (folder / MARKER).write_text(json.dumps(doc, indent=1) + "\n")


def replace_refusal(path: PathLike, kind: str, command: str | None = None) -> str | None:
    """Why the existing thing at ``path`` may not be replaced by a new ``kind`` output, or None if it may.

    A file may replace a regular file; a folder may replace an empty folder or one strata wrote (its marker
    lists everything in it and, when ``command`` is given, names that command). Nothing else is replaced.
    """
    path = Path(path)
    found = _kind_of(path)
    if found is None:
        return None
    if found == "link":
        return "is a symbolic link; refusing to replace it (remove it or choose another path)"
    if found == "special":
        return "is not a regular file or folder; refusing to replace it"
    if found != kind:
        return (f"is an existing {found}, but this output is a {kind}; refusing to replace it "
                f"(remove it or choose another path)")
    if kind == FILE:
        return None
    present = _entries(path) | ({MARKER} if (path / MARKER).exists() else set())
    if not present:
        return None
    marker = read_marker(path)
    if marker is None:
        return (f"is a folder strata did not write (it has no {MARKER}); refusing to replace it "
                "(choose a new or empty folder)")
    if command is not None and marker.get("command") != command:
        return (f"was written by `strata {marker.get('command')}`, not `strata {command}`; refusing to replace "
                "it (choose another folder)")
    foreign = sorted(_entries(path) - set(marker["entries"]))
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        return (f"holds {foreign[0]}{more}, which strata did not write; refusing to replace it (move "
                f"{'them' if more else 'it'} out or choose another folder)")
    return None


def _check_output(out: Output, inputs: list[tuple[Path, Path]], command: str, overwrite: bool) -> None:
    path, option = Path(out.path), out.option
    target = _resolved(path)
    rules = ((lambda r: target == r, "is the input {}; the output must not replace an input"),
             (lambda r: target in r.parents, "holds the input {}; the output must not replace an input"),
             (lambda r: r in target.parents, "lies inside the input {}; write outputs outside the inputs"))
    for clash, message in rules:  # the closest relation first: "is" before "holds" before "lies inside"
        for given, resolved in inputs:
            if clash(resolved):
                raise InputError(path, option, message.format(given))
    cwd = _resolved(Path.cwd())
    if target == cwd or target in cwd.parents:
        raise InputError(path, option, f"is the current folder{'' if target == cwd else ' or holds it'}; "
                         "name a new folder for the output")
    found = _kind_of(path)
    if found is not None:
        if found == out.kind and not overwrite:
            if found == FILE and not out.replaceable:
                raise InputError(path, option, "exists; pass --overwrite to replace it")
            if found == FOLDER and (_entries(path) or (path / MARKER).exists()):
                raise InputError(path, option, f"is a folder that is not empty; choose a new or empty folder, or "
                                 f"pass --overwrite to replace an earlier `strata {command}` output")
        reason = replace_refusal(path, out.kind, command)
        if reason is not None:
            raise InputError(path, option, reason)
    _check_writable(path, option)


def _check_writable(path: Path, option: str) -> None:
    """The nearest existing folder above ``path`` must be a folder we can create the temporary name in."""
    parent = Path(os.path.abspath(path)).parent
    while not os.path.lexists(parent):
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(path, option, f"cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(path, option, f"cannot be written: no permission to write in {parent}")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise InputError(path, option, f"cannot be written in {parent}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)


def plan_outputs(command: str, outputs: Iterable[Output], inputs: Iterable[PathLike | None] = (),
                 overwrite: bool = False) -> OutputPlan:
    """Check every output against the rules of this module before any work is done; raise InputError on the
    first that breaks one. The plan stays current for the rest of the command (markers name ``command``)."""
    outs = tuple(outputs)
    ins = [(Path(p), _resolved(p)) for p in inputs if p is not None]
    for k, out in enumerate(outs):
        _check_output(out, ins, command, overwrite)
        target = _resolved(out.path)
        for other in outs[:k]:
            there = _resolved(other.path)
            if target == there or target in there.parents or there in target.parents:
                raise InputError(out.path, out.option, f"overlaps the output {other.path} ({other.option}); give "
                                 "each output its own path")
    plan = OutputPlan(command, outs, overwrite)
    _PLAN.set(plan)
    return plan


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and missing folders above it; return those created, deepest first."""
    created = []
    probe = folder
    while not os.path.lexists(probe):
        created.append(probe)
        probe = probe.parent
    folder.mkdir(parents=True, exist_ok=True)
    return created


def _remove(path: Path) -> None:
    if _kind_of(path) == FOLDER:
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        path.unlink()


def _option_for(dest: Path) -> str:
    plan = current_plan()
    if plan is not None:
        target = _resolved(dest)
        for out in plan.outputs:
            if _resolved(out.path) == target:
                return out.option
    return "output"


def _put_in_place(tmp: Path, dest: Path) -> None:
    kind = FOLDER if _kind_of(tmp) == FOLDER else FILE
    reason = replace_refusal(dest, kind)
    if reason is not None:
        raise InputError(dest, _option_for(dest), reason)
    if kind == FILE or _kind_of(dest) is None:
        os.replace(tmp, dest)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=dest.parent))
    os.rmdir(old)
    os.rename(dest, old)
    try:
        os.rename(tmp, dest)
    except BaseException:
        os.rename(old, dest)
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(dest: PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; on success put it in place of ``dest``, on any error or
    interrupt remove it (and the folders made for it).

    Works for files and folders alike: the caller creates whatever it wants at the yielded path. A folder
    gets the output marker; an existing ``dest`` is replaced only as :func:`replace_refusal` allows.
    """
    dest = Path(os.path.abspath(Path(dest).expanduser()))
    created = _make_parents(dest.parent)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".part" + dest.suffix, dir=dest.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    tmp.unlink()
    done = False
    try:
        yield tmp
        if _kind_of(tmp) == FOLDER:
            plan = current_plan()
            write_marker(tmp, plan.command if plan is not None else None)
        _put_in_place(tmp, dest)
        done = True
    finally:
        _remove(tmp)
        if not done:
            for folder in created:
                with contextlib.suppress(OSError):
                    folder.rmdir()
