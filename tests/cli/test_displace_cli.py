"""``strata displace``: a bunny bake end to end, and bad input (one error line, exit 2, no file)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh

from strata.cli import main
from strata.exchange.model_file import read_displaced_glb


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


@pytest.mark.parametrize("index", [99, -1])
def test_a_face_index_out_of_range_is_one_line_not_an_index_error(tmp_path, run_bad, index):
    sphere = trimesh.creation.icosphere(1)
    faces = sphere.faces.copy()
    faces[3, 2] = index  # a negative index would wrap to the last vertex
    high = tmp_path / "high.ply"
    trimesh.Trimesh(sphere.vertices, faces, process=False).export(high)
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(high), "--faces", "20", "-o", str(out)], out)
    assert err.endswith(f"high.ply: faces[3]: vertex index {index} is outside 0..41")


def test_a_texture_memory_cannot_hold_is_refused_with_the_bytes(tmp_path, run_bad, monkeypatch):
    from strata.core import memory

    high = tmp_path / "high.ply"
    trimesh.creation.icosphere(2).export(high)
    monkeypatch.setattr(memory, "available_bytes", lambda: 2 << 30)
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(high), "--faces", "50", "-o", str(out), "--texture", "8192"], out)
    assert "--texture: texture: baking a 8192×8192 texture (about 256 bytes a texel) needs 16.0 GiB of memory, " \
           "more than the 2.0 GiB available" in err
    err = run_bad(["displace", str(high), "--faces", "50", "-o", str(out), "--max-distance", "nan"], out)
    assert "--max-distance: max_distance: expected a finite number, got NaN" in err


def test_faces_on_a_non_manifold_scan_points_to_base(tmp_path, run_bad):
    sphere = trimesh.creation.icosphere(2)
    a, b = sphere.faces[0][:2]
    extra = len(sphere.vertices)
    vertices = np.vstack([sphere.vertices, [[0.0, 0.0, 2.0]]])  # a fin on one edge: three triangles share it
    high = tmp_path / "fin.ply"
    trimesh.Trimesh(vertices, np.vstack([sphere.faces, [[a, b, extra]]]), process=False).export(high)
    out = tmp_path / "m.glb"
    err = run_bad(["displace", str(high), "--faces", "100", "-o", str(out)], out)
    assert "fin.ply: faces: the scan is not manifold (1 edges are shared by more than two triangles)" in err
    assert "--base LOW.ply" in err and "--faces F" not in err


def test_the_atlas_density_is_in_the_mesh_s_units(tmp_path, capsys):
    """The atlas is packed on a copy scaled to about 100 units; its texels per unit are reported unscaled."""
    high = tmp_path / "small.ply"
    trimesh.creation.icosphere(3, radius=0.1).export(high)
    out = tmp_path / "m.glb"
    assert main(["displace", str(high), "--faces", "200", "-o", str(out), "--texture", "64"]) == 0
    reported = float(re.search(r"([\d.]+) texels/unit", capsys.readouterr().out).group(1))
    dmap = read_displaced_glb(out)
    mesh, (h, w) = dmap.base, dmap.size
    p, f = mesh.positions.astype(np.float64), mesh.faces
    uv = mesh.uvs.astype(np.float64) * [w, h]
    area = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1).sum()
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    texels = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]).sum()
    assert reported == pytest.approx(np.sqrt(texels / area), rel=0.05) and reported > 50
