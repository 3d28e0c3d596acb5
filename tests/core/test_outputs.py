"""strata.core.outputs: outputs never destroy what strata did not write; temporary names never outlive a run;
and the numba cache falls back to a user folder when the package cannot be written."""

from __future__ import annotations

import contextvars
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import strata
from strata.core.errors import InputError
from strata.core.outputs import FILE, FOLDER, MARKER, Output, atomic_path, plan_outputs, read_marker


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def planned(*args, **kwargs):
    """plan_outputs in a context of its own, as strata.cli.main runs each command."""
    return contextvars.copy_context().run(plan_outputs, *args, **kwargs)


# -- atomic_path -----------------------------------------------------------------------------------------


def test_a_folder_gets_a_marker_listing_what_it_holds(tmp_path):
    with atomic_path(tmp_path / "out") as tmp:
        (tmp / "sub").mkdir(parents=True)
        (tmp / "sub" / "a.txt").write_text("a")
        (tmp / "b.txt").write_text("b")
    marker = read_marker(tmp_path / "out")
    assert marker["command"] is None and marker["entries"] == ["b.txt", "sub", "sub/a.txt"]
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, '{"entries": [' + "9" * 5000 + "]}", "{not json",
                                  '["entries"]'])
def test_a_damaged_marker_is_no_marker_and_the_folder_is_kept(tmp_path, text):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / MARKER).write_text(text)
    (tmp_path / "out" / "mine.txt").write_text("mine")
    assert read_marker(tmp_path / "out") is None  # not a RecursionError or ValueError traceback
    with pytest.raises(InputError, match="strata did not write"):
        planned("render", [Output(tmp_path / "out", FOLDER)], overwrite=True)
    assert (tmp_path / "out" / "mine.txt").read_text() == "mine"


def test_a_marked_folder_is_replaced_whole(tmp_path):
    for text in ("first", "second"):
        with atomic_path(tmp_path / "out") as tmp:
            tmp.mkdir()
            (tmp / text).write_text(text)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [MARKER, "second"]
    assert leftovers(tmp_path) == []


def test_a_file_replaces_a_file(tmp_path):
    for text in ("first", "second"):
        with atomic_path(tmp_path / "out.txt") as tmp:
            tmp.write_text(text)
    assert (tmp_path / "out.txt").read_text() == "second" and leftovers(tmp_path) == []


@pytest.mark.parametrize("make, kind, message", [
    (lambda p: (p.mkdir(), (p / "notes.txt").write_text("mine")), FOLDER, "did not write"),
    (lambda p: p.write_text("mine"), FOLDER, "is an existing file"),
    (lambda p: (p.mkdir(), (p / "notes.txt").write_text("mine")), FILE, "is an existing folder"),
    (lambda p: p.mkdir(), FILE, "is an existing folder"),
])
def test_what_strata_did_not_write_is_never_replaced(tmp_path, make, kind, message):
    dest = tmp_path / "dest"
    make(dest)
    before = {p.name: p.read_bytes() for p in dest.iterdir()} if dest.is_dir() else dest.read_bytes()
    with pytest.raises(InputError, match=message), atomic_path(dest) as tmp:
        if kind == FOLDER:
            tmp.mkdir()
            (tmp / "new.txt").write_text("new")
        else:
            tmp.write_text("new")
    after = {p.name: p.read_bytes() for p in dest.iterdir()} if dest.is_dir() else dest.read_bytes()
    assert after == before
    assert leftovers(tmp_path) == []


def test_a_user_file_added_to_a_marked_folder_keeps_it(tmp_path):
    with atomic_path(tmp_path / "out") as tmp:
        tmp.mkdir()
        (tmp / "frame.png").write_bytes(b"png")
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"holds notes\.txt, which strata did not write"), \
            atomic_path(tmp_path / "out") as tmp:
        tmp.mkdir()
    assert (tmp_path / "out" / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_a_failed_or_interrupted_write_leaves_nothing(tmp_path, error):
    dest = tmp_path / "new" / "deeper" / "out"
    with pytest.raises(error), atomic_path(dest) as tmp:
        tmp.mkdir()
        (tmp / "half.png").write_bytes(b"half")
        raise error
    assert list(tmp_path.iterdir()) == []  # the folders made for it are gone too


# -- plan_outputs ----------------------------------------------------------------------------------------


def test_existing_file_needs_overwrite(tmp_path):
    (tmp_path / "a.json").write_text("old")
    with pytest.raises(InputError, match="exists; pass --overwrite") as err:
        planned("sfm", [Output(tmp_path / "a.json")])
    assert err.value.field == "-o" and err.value.source == str(tmp_path / "a.json")
    planned("sfm", [Output(tmp_path / "a.json")], overwrite=True)
    planned("view", [Output(tmp_path / "a.json", FILE, "--screenshot", replaceable=True)])
    assert (tmp_path / "a.json").read_text() == "old" and leftovers(tmp_path) == []


def test_folders(tmp_path):
    (tmp_path / "empty").mkdir()
    planned("render", [Output(tmp_path / "empty", FOLDER)])  # an empty folder is fine
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "a.txt").write_text("a")
    for overwrite, message in ((False, "not empty; choose a new or empty folder, or pass --overwrite"),
                               (True, "strata did not write")):
        with pytest.raises(InputError, match=message):
            planned("render", [Output(tmp_path / "mine", FOLDER)], overwrite=overwrite)
    with atomic_path(tmp_path / "ours") as tmp:
        tmp.mkdir()
        (tmp / "x.png").write_bytes(b"x")
    (tmp_path / "ours" / MARKER).write_text(json.dumps({"command": "render", "entries": ["x.png"]}))
    planned("render", [Output(tmp_path / "ours", FOLDER)], overwrite=True)
    with pytest.raises(InputError, match="was written by `strata render`, not `strata segment`"):
        planned("segment", [Output(tmp_path / "ours", FOLDER)], overwrite=True)


@pytest.mark.parametrize("output, message", [
    ("in", "is the input"),
    ("in/file.txt", "is the input"),
    ("in/sub/out", "lies inside the input"),
    (".", "holds the input"),
])
def test_inputs_are_never_outputs(tmp_path, monkeypatch, output, message):
    (tmp_path / "in" / "sub").mkdir(parents=True)
    (tmp_path / "in" / "file.txt").write_text("data")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    with pytest.raises(InputError, match=message):
        planned("track", [Output(tmp_path / output, FOLDER)], [tmp_path / "in", tmp_path / "in" / "file.txt"],
                overwrite=True)


def test_inputs_are_compared_through_links(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "data")
    with pytest.raises(InputError, match="is the input"):
        planned("track", [Output(tmp_path / "data", FOLDER)], [tmp_path / "link"])


def test_the_current_folder_is_never_an_output(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match="is the current folder"):
        planned("render", [Output(Path("."), FOLDER)])
    with pytest.raises(InputError, match="current folder or holds it"):
        planned("render", [Output(Path(".."), FOLDER)], overwrite=True)


def test_outputs_must_not_overlap(tmp_path):
    with pytest.raises(InputError, match="overlaps the output"):
        planned("sfm", [Output(tmp_path / "a.json"), Output(tmp_path / "a.json", FILE, "--model")])


def test_a_parent_that_is_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is not a folder"):
        planned("hull", [Output(tmp_path / "f" / "deeper" / "out.ply")])
    assert (tmp_path / "f").read_text() == "x"


def test_an_unwritable_parent(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as root: chmod does not stop writing (test_a_parent_that_is_a_file covers it)")
        with pytest.raises(InputError, match="cannot be written"):
            planned("hull", [Output(locked / "new" / "out.ply")])
    finally:
        locked.chmod(0o755)


def test_a_plan_names_the_command_in_markers(tmp_path):
    def run():
        plan_outputs("relight render", [Output(tmp_path / "out", FOLDER)])
        with atomic_path(tmp_path / "out") as tmp:
            tmp.mkdir()

    contextvars.copy_context().run(run)
    assert read_marker(tmp_path / "out")["command"] == "relight render"


# -- numba's cache ---------------------------------------------------------------------------------------


def test_numba_cache_dir_choice(tmp_path):
    (tmp_path / "file").write_text("")
    readonly = str(tmp_path / "file" / "strata")  # its __pycache__ cannot be made, even by root
    assert strata.numba_cache_dir(str(tmp_path / "pkg"), {}) is None  # writable: numba's own place
    assert strata.numba_cache_dir(readonly, {"NUMBA_CACHE_DIR": "/mine"}) is None  # the user's choice stands
    xdg = tmp_path / "xdg"
    assert strata.numba_cache_dir(readonly, {"XDG_CACHE_HOME": str(xdg)}) == str(xdg / "strata" / "numba")
    home = tmp_path / "home"
    assert strata.numba_cache_dir(readonly, {"HOME": str(home)}) == str(home / ".cache" / "strata" / "numba")
    fallback = strata.numba_cache_dir(readonly, {"XDG_CACHE_HOME": str(tmp_path / "file" / "cache")})
    assert fallback is not None and Path(fallback).name == "numba" and not fallback.startswith(str(tmp_path))


def test_a_read_only_install_runs(tmp_path):
    """A copy of the package whose __pycache__ folders cannot be written (regular files in their place)."""
    package = tmp_path / "site" / "strata"
    shutil.copytree(Path(strata.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [package, *(p for p in package.rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(tmp_path / "site"), XDG_CACHE_HOME=str(tmp_path / "cache"), PYTHONDONTWRITEBYTECODE="1")
    code = "import os, strata.cli; print(strata.cli.__file__); print(os.environ['NUMBA_CACHE_DIR'])"
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    where, cache = result.stdout.split()
    assert where.startswith(str(package)) and cache == str(tmp_path / "cache" / "strata" / "numba")
    result = subprocess.run([sys.executable, "-m", "strata", "--version"], env=env, capture_output=True, text=True,
                            timeout=120, cwd=tmp_path)
    assert result.returncode == 0 and result.stdout.strip() == f"strata {strata.__version__}", result.stderr
