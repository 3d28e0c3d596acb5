"""`strata capture` and `strata eval views` end to end on a small glossy synthetic turntable, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.cli import main
from strata.core.images import write_png
from strata.exchange.glb import read_model_glb, write_model_glb
from strata.synthetic.turntable import write_synthetic_capture

SMALL = ["--resolution", "64", "--faces", "1500", "--texture", "128"]


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    return write_synthetic_capture(tmp_path_factory.mktemp("cap") / "capture", views=48, size=(160, 120), gloss=0.6)


@pytest.fixture(scope="module")
def model_file(capture_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "model.glb"
    assert main(["capture", str(capture_dir), "-o", str(out), "--basis", "4,1,1", *SMALL]) == 0
    return out


def test_capture_writes_a_view_dependent_model_and_its_stage_table(model_file):
    model = read_model_glb(model_file)
    assert model.parameter == "view" and model.lut.domain == "sphere" and model.basis_counts == (4, 1, 1)
    assert 1000 < len(model.mesh.faces) <= 1550 and max(model.texture.size) <= 128  # the decimator stops near F
    stages = json.loads(model_file.with_suffix(".json").read_text())["stages"]
    assert list(stages) == ["hull", "simplify", "atlas", "warp", "texture", "write"]
    assert all(s["seconds"] >= 0 and s["peak_mb"] > 0 for s in stages.values())


def test_held_out_views_dt_beats_flat_on_a_glossy_object(capture_dir, tmp_path):
    out = tmp_path / "eval"
    # 42 views build, 6 are held out; measured: DT 16/4/4 +0.95 dB over flat, VDTM +1.4 dB at 25× DT's bytes
    assert main(["eval", "views", str(capture_dir), "--holdout", "6", "--folds", "1", "--bases", "4,1,1:16,4,4",
                 "-o", str(out), "--resolution", "96", "--faces", "3000", "--texture", "256"]) == 0
    rows = {r["method"]: r for r in json.loads((out / "views_eval.json").read_text())}
    assert set(rows) == {"DT 4/1/1", "DT 16/4/4", "flat", "VDTM"} and rows["flat"]["views"] == 6
    assert rows["DT 16/4/4"]["psnr"] > rows["flat"]["psnr"] + 0.5
    assert rows["VDTM"]["psnr"] > rows["flat"]["psnr"] and rows["VDTM"]["bytes"] > 5 * rows["DT 16/4/4"]["bytes"]
    assert rows["flat"]["psnr"] > 20
    assert (out / "views_eval.png").is_file() and (out / "views_pictures.png").is_file()


def test_masks_that_give_an_empty_hull(capture_dir, tmp_path, run_bad):
    masks = tmp_path / "masks"
    masks.mkdir()
    for k, name in enumerate(sorted(p.name for p in (capture_dir / "images").iterdir())):
        m = np.zeros((120, 160), bool)
        m[5:15, (k * 9) % 140:(k * 9) % 140 + 10] = True  # a small patch that moves from view to view
        write_png(masks / name, m)
    out = tmp_path / "m.glb"
    line = run_bad(["capture", str(capture_dir), "--masks", str(masks), "-o", str(out), *SMALL], out)
    assert "silhouettes" in line or "bounding box" in line


def test_an_atlas_that_cannot_fit_the_texture(capture_dir, tmp_path, run_bad):
    out = tmp_path / "m.glb"
    line = run_bad(["capture", str(capture_dir), "-o", str(out), "--resolution", "64", "--faces", "1500",
                            "--texture", "16"], out)
    assert "--resolution" in line and "charts" in line


def test_a_view_that_sees_none_of_the_mesh(capture_dir, model_file, tmp_path, run_bad):
    model = read_model_glb(model_file)
    shifted = tmp_path / "elsewhere.glb"
    mesh = model.mesh
    far = type(mesh)(mesh.positions + np.float32([0, 0, 50]), mesh.faces, mesh.uvs, mesh.normals)
    write_model_glb(shifted, type(model)(far, model.texture, model.lut, model.parameter))
    test = tmp_path / "test.json"
    test.write_text(json.dumps([json.loads((capture_dir / "cameras.json").read_text())[0]]))
    out = tmp_path / "eval"
    line = run_bad(["eval", "views", str(capture_dir), str(shifted), "--test", str(test), "-o", str(out)],
                   out)
    assert "visibility: this view sees none of the mesh" in line
