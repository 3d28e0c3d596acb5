"""`strata batch` (issue 19): `strata capture` over a collection on a 2-worker Dask LocalCluster, one bad capture
failing alone, resuming, per-object logs and the summary, and nothing written outside OUT."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import pytest

from strata.cli import main
from strata.core.outputs import MARKER, read_marker
from strata.synthetic.turntable import write_synthetic_capture

SMALL = ["--resolution", "32", "--faces", "300", "--texture", "64", "--no-mvs"]  # the hull alone: fast


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    return write_synthetic_capture(tmp_path_factory.mktemp("one") / "capture", views=12, size=(64, 64))


def collection_of(root: Path, capture: Path, names: list[str]) -> Path:
    coll = root / "collection"
    for name in names:
        shutil.copytree(capture, coll / name)
    return coll


def tree(root: Path, leave_out: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``root`` but ``leave_out``: its size and modification time."""
    found = {}
    for dirpath, dirs, files in os.walk(root):
        if Path(dirpath) == leave_out.parent and leave_out.name in dirs:
            dirs.remove(leave_out.name)
        for name in (*dirs, *files):
            st = os.lstat(Path(dirpath) / name)
            found[str(Path(dirpath, name).relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return found


def summary(out: Path) -> dict[str, dict]:
    return {row["object"]: row for row in json.loads((out / "batch_summary.json").read_text())["objects"]}


def test_a_batch_on_a_local_cluster_fails_the_bad_capture_alone_and_resumes(capture, tmp_path, monkeypatch, capsys):
    coll = collection_of(tmp_path, capture, ["a", "b", "broken", "c"])
    (coll / "broken" / "cameras.json").write_text('[{"file": ')  # cut short, as by a failed copy
    (coll / "notes").mkdir()  # not a capture: left out, not failed
    out = tmp_path / "out"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    before = tree(tmp_path, out)

    assert main(["batch", str(coll), "-o", str(out), "--workers", "2", *SMALL]) == 1
    captured = capsys.readouterr()
    assert "1 of 4 objects failed: broken" in captured.err
    assert "local Dask cluster of 2 workers" in captured.out and "left out: notes" in captured.out
    rows = summary(out)
    assert list(rows) == ["a", "b", "broken", "c"]
    for name in "abc":
        row = rows[name]
        assert row["status"] == "done" and row["views"] == 12 and 0 < row["faces"] <= 300, row
        assert row["seconds"] > 0 and row["peak_mb"] > 50 and 0.9 < row["iou_min"] <= row["iou_mean"] <= 1, row
        assert (out / name / "model.glb").stat().st_size > 1000
        assert "hull reprojection IoU" in (out / name / "log.txt").read_text()  # capture's own report, per object
        assert read_marker(out / name)["command"] == "batch"
    bad = rows["broken"]
    assert bad["status"] == "failed" and "cameras.json" in bad["reason"] and "not valid JSON" in bad["reason"]
    # the failed object keeps its log (with the traceback) and its result, and nothing that looks like a model
    assert sorted(p.name for p in (out / "broken").iterdir()) == [MARKER, "log.txt", "result.json"]
    assert "InputError" in (out / "broken" / "log.txt").read_text()
    with open(out / "batch_summary.csv") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["done", "done", "failed", "done"]
    assert "IoU min" in captured.out and bad["reason"] in captured.out  # the table is printed too
    # nothing outside OUT changed; inside, only the objects and the summary (the cluster's scratch is gone)
    assert tree(tmp_path, out) == before and not list(cwd.iterdir())
    assert sorted(p.name for p in out.iterdir()) == ["a", "b", "batch_summary.csv", "batch_summary.json", "broken",
                                                     "c"]

    # the capture is repaired: a second run skips the done objects and redoes only the failed one
    shutil.copy(capture / "cameras.json", coll / "broken" / "cameras.json")
    models = {name: (out / name / "model.glb").stat().st_mtime_ns for name in "abc"}
    assert main(["batch", str(coll), "-o", str(out), *SMALL]) == 0
    assert "3 done earlier, 1 to run" in capsys.readouterr().out
    rows = summary(out)
    assert [rows[n]["status"] for n in ("a", "b", "broken", "c")] == ["done earlier"] * 2 + ["done", "done earlier"]
    assert rows["a"]["views"] == 12 and rows["broken"]["faces"] <= 300  # earlier statistics are kept
    assert {name: (out / name / "model.glb").stat().st_mtime_ns for name in "abc"} == models


def test_options_pass_through_foreign_folders_are_left_and_overwrite_redoes(capture, tmp_path, capsys):
    coll = collection_of(tmp_path, capture, ["a", "b", "c"])
    shutil.copytree(coll / "a" / "masks", coll / "a" / "sil")
    out = tmp_path / "out"
    (out / "c").mkdir(parents=True)
    (out / "c" / "mine.txt").write_text("the user's")

    argv = ["batch", str(coll), "-o", str(out), "--workers", "0", *SMALL]
    assert main([*argv, "--masks", "sil", "--faces", "200"]) == 1
    rows = summary(out)
    assert rows["a"]["status"] == "done" and rows["a"]["faces"] <= 200  # --faces and --masks reached capture
    assert rows["b"]["status"] == "failed" and "sil" in rows["b"]["reason"]  # b has no sil/ folder
    assert rows["c"]["status"] == "failed" and "strata did not write" in rows["c"]["reason"]
    assert sorted(p.name for p in (out / "c").iterdir()) == ["mine.txt"]
    assert "2 of 3 objects failed" in capsys.readouterr().err

    result_a = (out / "a" / "result.json").read_text()
    assert main([*argv, "--overwrite"]) == 1  # redoes a and b; c is still not ours
    rows = summary(out)
    assert [rows[n]["status"] for n in "abc"] == ["done", "done", "failed"]
    assert (out / "a" / "result.json").read_text() != result_a and rows["a"]["faces"] > 200
    assert (out / "c" / "mine.txt").read_text() == "the user's"


def test_a_folder_without_captures_is_one_line_and_exit_2(capture, tmp_path, run_bad):
    (tmp_path / "empty").mkdir()
    line = run_bad(["batch", str(tmp_path / "empty"), "-o", str(tmp_path / "out")], tmp_path / "out")
    assert line.startswith("strata batch: error:") and "no captures to run: it has no sub-folders" in line
    (tmp_path / "empty" / "notes").mkdir()
    line = run_bad(["batch", str(tmp_path / "empty"), "-o", str(tmp_path / "out")], tmp_path / "out")
    assert "none of its 1 sub-folders is a capture (notes)" in line
    coll = collection_of(tmp_path, capture, ["a"])
    line = run_bad(["batch", str(coll), "-o", str(coll / "out")], coll / "out")
    assert "lies inside the input" in line


def test_a_scheduler_that_cannot_be_reached_is_one_line_and_leaves_nothing(capture, tmp_path, run_bad):
    coll = collection_of(tmp_path, capture, ["a"])
    out = tmp_path / "out"
    line = run_bad(["batch", str(coll), "-o", str(out), "--scheduler", "tcp://127.0.0.1:1", *SMALL], out)
    assert line.startswith("strata batch: error: tcp://127.0.0.1:1: --scheduler: cannot reach the Dask scheduler")
