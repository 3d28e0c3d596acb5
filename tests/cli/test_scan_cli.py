"""``strata scan build``: a Mitsuba stage of a bumpy sphere to a three-tier .glb that ``strata render`` draws, and
bad input (one error line naming the file and field, exit 2, no file)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

from strata.cli import main
from strata.core.images import read_image
from strata.exchange.model_file import read_any_glb
from strata.synthetic.mitsuba_stage import SMALL_STAGE, bumpy_sphere, mitsuba_unavailable, write_mitsuba_capture


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    if mitsuba_unavailable() is not None:
        pytest.skip(mitsuba_unavailable())
    mesh = bumpy_sphere(4)
    root = tmp_path_factory.mktemp("scan_cli")
    scan = root / "scan.ply"
    trimesh.Trimesh(mesh.positions, mesh.faces, process=False).export(scan)
    return scan, write_mitsuba_capture(root / "stage", mesh, SMALL_STAGE)


def test_build_writes_three_tiers_that_strata_render_draws(stage, tmp_path, capsys):
    scan, folder = stage
    out = tmp_path / "model.glb"
    assert main(["scan", "build", str(scan), str(folder), "-o", str(out), "--faces", "300", "--texture", "128"]) == 0
    text = capsys.readouterr().out
    assert f"{out.stat().st_size} bytes" in text
    assert f"{SMALL_STAGE.lights} lights" in text
    stored = read_any_glb(out)
    assert stored.appearance is not None and stored.appearance.parameter == "light"
    assert stored.appearance.lut.domain == "sphere" and len(stored.model.base.faces) <= 300
    light = json.loads((folder / "lights.json").read_text())[0]
    camera = json.loads((folder / "cameras.json").read_text())[0]
    world = np.asarray(camera["R"]).T @ light["direction"]
    pictures = tmp_path / "frames"
    assert main(["render", str(out), "--cameras", str(folder / "cameras.json"), "--index", "0",
                 f"--light={world[0]},{world[1]},{world[2]}", "--technique", "software-tetra", "-o",
                 str(pictures)]) == 0
    frame = read_image(next(pictures.glob("*.png")))[..., :3].astype(float)
    photo = read_image(folder / "images" / camera["file"])[..., :3].astype(float)
    mask = read_image(folder / "masks" / camera["file"]) > 0
    mask = mask if mask.ndim == 2 else mask[..., 0]
    mse = np.mean((frame[mask] - photo[mask]) ** 2)
    assert 10 * np.log10(255**2 / mse) > 22  # the photo it was fitted to, drawn back from the file


def test_missing_and_corrupt_scans_are_named(stage, tmp_path, run_bad):
    _, folder = stage
    out = tmp_path / "m.glb"
    assert "nothing.ply" in run_bad(["scan", "build", str(tmp_path / "nothing.ply"), str(folder), "-o", str(out)], out)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    assert "bad.ply" in run_bad(["scan", "build", str(bad), str(folder), "-o", str(out)], out)


def test_a_scan_the_cameras_do_not_see_is_refused(stage, tmp_path, run_bad):
    scan, folder = stage
    moved = tmp_path / "moved.ply"
    loaded = trimesh.load(scan, process=False)
    loaded.apply_translation([0, 0, -40])
    loaded.export(moved)
    out = tmp_path / "m.glb"
    line = run_bad(["scan", "build", str(moved), str(folder), "-o", str(out), "--faces", "300"], out)
    assert "object outside the cameras" in line and "cameras.json" in line


def test_a_photo_without_a_light_is_refused_naming_lights_json(stage, tmp_path, run_bad):
    scan, folder = stage
    copy = tmp_path / "stage"
    copy.mkdir()
    for part in ("images", "masks"):
        (copy / part).symlink_to(folder / part)
    (copy / "cameras.json").write_text((folder / "cameras.json").read_text())
    lights = json.loads((folder / "lights.json").read_text())
    (copy / "lights.json").write_text(json.dumps(lights[1:]))
    out = tmp_path / "m.glb"
    line = run_bad(["scan", "build", str(scan), str(copy), "-o", str(out)], out)
    assert "lights.json" in line and re.search(r"no light for", line)


def test_an_existing_output_is_not_replaced_without_overwrite(stage, tmp_path, run_bad):
    scan, folder = stage
    out = tmp_path / "mine.glb"
    out.write_bytes(b"not ours")
    assert "mine.glb" in run_bad(["scan", "build", str(scan), str(folder), "-o", str(out)])
    assert out.read_bytes() == b"not ours"
