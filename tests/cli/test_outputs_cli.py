"""Commands never destroy what they did not create (issue 18): each measured data-loss case now exits 2 with
one line and leaves the user's files byte for byte; --overwrite replaces only an earlier run's output; an
unwritable output fails before any work; Ctrl-C exits 130 with one line and no temporary output."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

import strata.cli.hull
import strata.cli.render
from strata.capture.tracks import write_tracks
from strata.cli import build_parser, main
from strata.core.outputs import MARKER, atomic_path, read_marker
from strata.exchange.model_file import write_model_glb
from strata.synthetic.glossy import GlossyModel
from strata.synthetic.tracks import synthetic_tracks
from strata.synthetic.turntable import write_synthetic_capture

RENDER = ["--technique", "software", "--size", "24x18"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A model, a scene folder (scene.json naming a model and a mesh), frames, a track file and a capture."""
    d = tmp_path_factory.mktemp("inputs")
    model = GlossyModel(size=(8, 16), views=16, basis=(2, 1, 1), rings=6, segments=8).build().stored()
    write_model_glb(d / "M.glb", model)
    (d / "scene").mkdir()
    write_model_glb(d / "scene" / "sphere.glb", model)
    trimesh.creation.box(extents=(4.0, 0.2, 4.0)).export(d / "scene" / "floor.ply")
    (d / "scene" / "scene.json").write_text(json.dumps({"objects": [
        {"model": "sphere.glb"}, {"mesh": "floor.ply", "translate": [0, -1.2, 0]}]}))
    (d / "frames").mkdir()
    rng = np.random.default_rng(0)
    for k in range(4):
        cv2.imwrite(str(d / "frames" / f"f{k}.png"), rng.integers(0, 255, (40, 48), dtype=np.uint8))
    write_tracks(d / "T.json", synthetic_tracks(frames=6, points=12).tracks)
    write_synthetic_capture(d / "capture", views=4, size=(40, 30))
    return d


def snapshot(path: Path) -> dict[str, bytes] | bytes:
    """Every byte under ``path`` (a file's bytes, or relative path → hash for a folder)."""
    if path.is_file():
        return path.read_bytes()
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).digest() for p in sorted(path.rglob("*"))
            if p.is_file()}


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and (".part" in p.name or
                                                                              ".probe" in p.name))


def user_folder(path: Path) -> Path:
    path.mkdir()
    (path / "notes.txt").write_text("my notes\n")
    (path / "photo.jpg").write_bytes(b"\xff\xd8\xff my photo")
    return path


def refused(run_bad, argv: list[str], watched: Path, *expect: str) -> str:
    before = snapshot(watched)
    line = run_bad(argv)
    assert snapshot(watched) == before, "the user's files changed"
    assert temporaries(watched.parent) == []
    for text in expect:
        assert text in line, line
    return line


# -- the measured cases ----------------------------------------------------------------------------------


def test_render_into_a_folder_of_user_files(inputs, tmp_path, run_bad):
    out = user_folder(tmp_path / "DIR")
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", str(out), *RENDER], out,
            f"{out}: -o: is a folder that is not empty", "--overwrite")
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", str(out), "--overwrite", *RENDER], out,
            "strata did not write")


def test_render_into_the_current_folder(inputs, tmp_path, run_bad, monkeypatch):
    here = user_folder(tmp_path / "here")
    monkeypatch.chdir(here)
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", ".", *RENDER], here, ".: -o: ")
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", ".", "--overwrite", *RENDER], here,
            "is the current folder")


def test_render_into_the_scene_folder(inputs, tmp_path, run_bad):
    scene = tmp_path / "scene"
    scene.mkdir()
    for name in ("scene.json", "sphere.glb", "floor.ply"):
        (scene / name).write_bytes((inputs / "scene" / name).read_bytes())
    refused(run_bad, ["render", str(scene / "scene.json"), "-o", str(scene), "--overwrite", *RENDER], scene,
            "holds the input")
    (scene / "models").mkdir()
    (scene / "models" / "sphere.glb").write_bytes((scene / "sphere.glb").read_bytes())
    (scene / "scene.json").write_text(json.dumps({"objects": [{"model": "models/sphere.glb"}]}))
    refused(run_bad, ["render", str(scene / "scene.json"), "-o", str(scene / "models"), "--overwrite", *RENDER],
            scene, "holds the input", "sphere.glb")  # a folder holding a model the scene names


def test_track_over_its_frames(inputs, tmp_path, run_bad):
    frames = tmp_path / "frames"
    frames.mkdir()
    for p in (inputs / "frames").iterdir():
        (frames / p.name).write_bytes(p.read_bytes())
    refused(run_bad, ["track", str(frames), "-o", str(frames), "--overwrite"], frames, "is the input")
    refused(run_bad, ["track", str(frames), "-o", str(frames / "tracks.json")], frames, "lies inside the input")


def test_sfm_over_its_input(inputs, tmp_path, run_bad):
    tracks = tmp_path / "T.json"
    tracks.write_bytes((inputs / "T.json").read_bytes())
    refused(run_bad, ["sfm", str(tracks), "-o", str(tracks), "--overwrite"], tracks, "is the input")


def test_hull_over_a_folder(inputs, tmp_path, run_bad):
    out = user_folder(tmp_path / "DIR.ply")
    for extra in ([], ["--overwrite"]):
        refused(run_bad, ["hull", str(inputs / "capture"), "-o", str(out), "--resolution", "16", *extra], out,
                "is an existing folder, but this output is a file")


def test_an_output_that_cannot_be_written_fails_before_any_work(inputs, tmp_path, run_bad, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the capture was read before the output was checked")

    monkeypatch.setattr(strata.cli.hull, "load_capture", no_work)
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    refused(run_bad, ["hull", str(inputs / "capture"), "-o", str(blocker / "hull.ply")], blocker, "is not a folder")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        if not os.access(locked, os.W_OK):  # root writes anyway: the file-as-parent case above stands in
            refused(run_bad, ["hull", str(inputs / "capture"), "-o", str(locked / "hull.ply")], locked,
                    "cannot be written")
    finally:
        locked.chmod(0o755)


# -- what --overwrite may replace ------------------------------------------------------------------------


def test_overwrite_replaces_an_earlier_run_and_nothing_else(inputs, tmp_path, run_bad, capsys):
    out = tmp_path / "frames"
    assert main(["render", str(inputs / "M.glb"), "-o", str(out), *RENDER]) == 0
    assert read_marker(out)["command"] == "render" and read_marker(out)["entries"] == ["view.png"]
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", str(out), *RENDER], out, "--overwrite")
    assert main(["render", str(inputs / "M.glb"), "-o", str(out), "--overwrite", "--technique", "software",
                 "--size", "12x9"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "view.png"]
    assert cv2.imread(str(out / "view.png")).shape[:2] == (9, 12)
    (out / "notes.txt").write_text("added by the user\n")
    refused(run_bad, ["render", str(inputs / "M.glb"), "-o", str(out), "--overwrite", *RENDER], out,
            "holds notes.txt, which strata did not write")
    (out / "notes.txt").unlink()
    refused(run_bad, ["segment", str(inputs / "capture"), "--alpha", "-o", str(out), "--overwrite"], out,
            "was written by `strata render`, not `strata segment`")
    capsys.readouterr()


def test_a_file_output_needs_overwrite(inputs, tmp_path, run_bad, capsys):
    out = tmp_path / "SFM.json"
    out.write_text("an older result")
    refused(run_bad, ["sfm", str(inputs / "T.json"), "-o", str(out)], out, "exists; pass --overwrite")
    assert main(["sfm", str(inputs / "T.json"), "-o", str(out), "--overwrite"]) == 0
    assert "points" in json.loads(out.read_text())
    capsys.readouterr()


def test_outputs_of_one_command_must_not_overlap(inputs, tmp_path, run_bad):
    line = run_bad(["sfm", str(inputs / "T.json"), "-o", str(tmp_path / "x.glb"), "--frames", str(inputs / "frames"),
                    "--model", str(tmp_path / "x.glb")], tmp_path / "x.glb")
    assert "--model: overlaps the output" in line


# -- Ctrl-C and the shared option ------------------------------------------------------------------------


def test_ctrl_c_exits_130_with_one_line_and_no_temporary(tmp_path, monkeypatch, capsys):
    def interrupted(args: argparse.Namespace) -> int:
        with atomic_path(args.output) as tmp:
            tmp.mkdir()
            (tmp / "half.png").write_bytes(b"half")
            raise KeyboardInterrupt

    monkeypatch.setattr(strata.cli.render, "run", interrupted)
    assert main(["render", "M.glb", "-o", str(tmp_path / "out")]) == 130
    captured = capsys.readouterr()
    assert captured.err == "strata: interrupted\n" and captured.out == ""
    assert list(tmp_path.iterdir()) == []


def _parsers(parser: argparse.ArgumentParser, name: str = "strata"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, child in action.choices.items():
                yield from _parsers(child, f"{name} {sub}")


def test_every_command_with_an_output_has_overwrite():
    with_output = []
    for name, parser in _parsers(build_parser()):
        options = {s for a in parser._actions for s in a.option_strings}
        if "-o" in options or name == "strata planar make":
            with_output.append(name)
            assert "--overwrite" in options, name
    assert len(with_output) >= 16, with_output
