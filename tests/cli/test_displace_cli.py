"""``strata displace``: a bunny bake end to end, and bad input (one error line, exit 2, no file)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh

from strata.cli import main
from strata.exchange.glb import read_displaced_glb


def test_bunny_bake_writes_a_model_that_reads_back(bunny_dir, tmp_path, capsys):
    out = tmp_path / "bunny.glb"
    assert main(["displace", str(bunny_dir / "bun_zipper.ply"), "--faces", "948", "-o", str(out),
                 "--texture", "128"]) == 0
    text = capsys.readouterr().out
    hit = float(re.search(r"([\d.]+) % of surface texels hit", text).group(1))
    assert hit > 99
    assert f"{out.stat().st_size} bytes" in text
    dmap = read_displaced_glb(out)
    assert len(dmap.base.faces) < 960 and max(dmap.size) <= 128
    scale = float(re.search(r"scale ([\d.e-]+)", text).group(1))
    assert dmap.scale == pytest.approx(scale, rel=1e-3)


def test_full_bunny_onto_a_3851_face_base_at_256(bunny_dir, tmp_path, capsys):
    out = tmp_path / "bunny.glb"
    assert main(["displace", str(bunny_dir / "bun_zipper.ply"), "--faces", "3851", "-o", str(out),
                 "--texture", "256"]) == 0
    text = capsys.readouterr().out
    assert float(re.search(r"([\d.]+) % of surface texels hit", text).group(1)) > 99.5
    assert read_displaced_glb(out).size[0] > 200


def test_base_far_from_the_high_mesh_is_refused_with_the_distance(tmp_path, run_bad):
    high, base = tmp_path / "high.ply", tmp_path / "base.ply"
    trimesh.creation.icosphere(3).export(high)
    trimesh.creation.icosphere(1).apply_translation([0, 0, 0.6]).export(base)
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(high), "--base", str(base), "-o", str(out)], out)
    assert "base.ply: positions: the base is 0.6" in err and "high.ply" in err


def test_non_manifold_base_is_refused(bunny_dir, tmp_path, run_bad):
    # the Stanford reductions are not manifold: res4 has 70 edges shared by four triangles
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(bunny_dir / "bun_zipper.ply"), "--base", str(bunny_dir / "bun_zipper_res4.ply"),
                   "-o", str(out)], out)
    assert "bun_zipper_res4.ply: faces: the base mesh is not manifold: 70 edges" in err


def test_base_without_uvs_that_cannot_be_atlased_is_refused(tmp_path, run_bad):
    high, base = tmp_path / "high.ply", tmp_path / "flat.ply"
    sphere = trimesh.creation.icosphere(3)
    sphere.export(high)
    # a base with no texture coordinates and no area on the sphere's surface: nothing to atlas
    trimesh.Trimesh(sphere.vertices[:3], np.array([[0, 0, 1], [1, 1, 2]]), process=False).export(base)
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(high), "--base", str(base), "-o", str(out)], out)
    assert "flat.ply: uvs: the base has no texture coordinates and cannot be atlased" in err


def test_options_are_checked(tmp_path, run_bad):
    high = tmp_path / "high.ply"
    trimesh.creation.icosphere(2).export(high)
    out = tmp_path / "m.glb"
    assert "one of them" in run_bad(["displace", str(high), "-o", str(out)], out)
    assert "one of them" in run_bad(["displace", str(high), "--faces", "10", "--base", str(high), "-o", str(out)], out)
    assert "--faces: faces: expected 4" in run_bad(["displace", str(high), "--faces", "100000", "-o", str(out)], out)
    assert "must end in .glb" in run_bad(["displace", str(high), "--faces", "50", "-o", str(tmp_path / "m.ply")])
    assert "HIGH: not found" in run_bad(["displace", str(tmp_path / "nope.ply"), "--faces", "50", "-o", str(out)], out)
