"""`strata hull` end to end on a small synthetic capture, and its bad-input contract."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh

from strata.cli import main
from strata.synthetic.turntable import write_synthetic_capture


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    return write_synthetic_capture(tmp_path_factory.mktemp("cap") / "capture", views=12, size=(160, 120))


def test_hull_writes_a_watertight_mesh_and_summary(capture_dir, tmp_path, capsys):
    out = tmp_path / "hull.ply"
    assert main(["hull", str(capture_dir), "-o", str(out), "--resolution", "64"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "watertight yes" in line and "faces" in line and "peak" in line
    mesh = trimesh.load(out)
    assert mesh.is_watertight and mesh.volume > 0.3


def test_voxel_method_and_decimation(capture_dir, tmp_path):
    out = tmp_path / "hull.obj"
    assert main(["hull", str(capture_dir), "-o", str(out), "-n", "48", "--method", "voxel", "--faces", "500"]) == 0
    assert len(trimesh.load(out, force="mesh").faces) <= 550  # a few collapses may be refused to stay manifold


def test_count_mismatch(capture_dir, tmp_path, run_bad):
    bad = tmp_path / "cap"
    shutil.copytree(capture_dir, bad)
    cams = json.loads((bad / "cameras.json").read_text())
    (bad / "cameras.json").write_text(json.dumps(cams[:-1]))
    err = run_bad(["hull", str(bad), "-o", str(tmp_path / "h.ply")], tmp_path / "h.ply")
    assert "cameras.json" in err and "cameras" in err


def test_truncated_image(capture_dir, tmp_path, run_bad):
    bad = tmp_path / "cap"
    shutil.copytree(capture_dir, bad)
    victim = sorted((bad / "masks").iterdir())[3]
    victim.write_bytes(victim.read_bytes()[:200])
    err = run_bad(["hull", str(bad), "-o", str(tmp_path / "h.ply")], tmp_path / "h.ply")
    assert victim.name in err


def test_non_finite_camera(capture_dir, tmp_path, run_bad):
    bad = tmp_path / "cap"
    shutil.copytree(capture_dir, bad)
    text = (bad / "cameras.json").read_text()
    cams = json.loads(text)
    cams[2]["t"][0] = float("nan")
    (bad / "cameras.json").write_text(json.dumps(cams))
    err = run_bad(["hull", str(bad), "-o", str(tmp_path / "h.ply")], tmp_path / "h.ply")
    assert "view_002.png.t" in err


def test_empty_mask(capture_dir, tmp_path, run_bad):
    from strata.core.images import write_png

    bad = tmp_path / "cap"
    shutil.copytree(capture_dir, bad)
    write_png(bad / "masks" / "view_005.png", np.zeros((120, 160), dtype=bool))
    err = run_bad(["hull", str(bad), "-o", str(tmp_path / "h.ply")], tmp_path / "h.ply")
    assert "view_005.png" in err and "mask" in err


def test_bbox_no_camera_sees(capture_dir, tmp_path, run_bad):
    out = tmp_path / "h.ply"
    err = run_bad(["hull", str(capture_dir), "-o", str(out), "--bbox", "100,100,100,101,101,101"], out)
    assert "--bbox" in err and "no camera sees" in err


def test_unknown_layout(tmp_path, run_bad):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("hello")
    out = tmp_path / "h.ply"
    err = run_bad(["hull", str(tmp_path / "junk"), "-o", str(out)], out)
    assert "layout" in err


@pytest.mark.parametrize("value", ["nan", "inf", "-0.5"])
def test_line_tolerance_must_be_a_finite_number_at_least_zero(capture_dir, tmp_path, run_bad, value):
    out = tmp_path / "h.ply"
    err = run_bad(["hull", str(capture_dir), "-o", str(out), "--line-tolerance", value], out)
    assert err.startswith("strata hull: error: --line-tolerance: line_tolerance: ")
    assert "finite" in err or "must be ≥ 0" in err


def test_views_that_do_not_enclose_the_object_say_what_to_do(capture_dir, tmp_path, run_bad):
    """All cameras in one place: the silhouette cones are unbounded. The advice fits capture and hull alike."""
    same = tmp_path / "same"
    shutil.copytree(capture_dir, same)
    cams = json.loads((same / "cameras.json").read_text())
    for cam in cams[1:]:
        cam.update(R=cams[0]["R"], t=cams[0]["t"])
    (same / "cameras.json").write_text(json.dumps(cams))
    for command, out in (("hull", tmp_path / "h.ply"), ("capture", tmp_path / "m.glb")):
        err = run_bad([command, str(same), "-o", str(out), "--resolution", "32"], out)
        assert "the views do not enclose the object" in err, err
        assert "add views from other directions, or give the box to carve (strata hull --bbox)" in err


def test_a_voxel_grid_memory_cannot_hold_is_refused_before_carving(capture_dir, tmp_path, run_bad, monkeypatch):
    from strata.core import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 64 << 30)  # this test's verdict on any machine
    out = tmp_path / "h.ply"
    err = run_bad(["hull", str(capture_dir), "-o", str(out), "--method", "voxel", "--resolution", "4096"], out)
    assert "--resolution: resolution: voxel carving 4096³ samples (about 6 bytes a sample) needs 384.0 GiB of " \
           "memory, more than the 64.0 GiB available" in err
