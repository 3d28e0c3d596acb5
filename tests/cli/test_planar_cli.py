"""`strata planar make|build|eval`: the synthetic capture, the model file, the held-out table, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.images import write_png
from strata.exchange.model_file import read_model_glb
from strata.synthetic.planar_relief import write_planar_relief_capture


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return write_planar_relief_capture(tmp_path_factory.mktemp("planar") / "plate", 24, 4, (160, 120))


def test_make_writes_a_native_capture_with_split_and_corners(tmp_path):
    dest = tmp_path / "plate"
    assert main(["planar", "make", str(dest), "--train", "6", "--test", "2", "--image-size", "160x120"]) == 0
    assert len(read_native(dest)) == 8
    split = json.loads((dest / "split.json").read_text())
    assert len(split["train"]) == 6 and len(split["test"]) == 2
    assert sorted(json.loads((dest / "corners.json").read_text())) == sorted(split["train"] + split["test"])
    assert Image.open(dest / "images" / "test_000.png").size == (160, 120)


def test_build_writes_a_view_dependent_model(capture, tmp_path, capsys):
    out = tmp_path / "plate.glb"
    assert main(["planar", "build", str(capture), "-o", str(out), "--basis", "3,1,1", "--size", "32"]) == 0
    model = read_model_glb(out)
    assert model.parameter == "view" and model.basis_counts == (3, 1, 1) and model.texture.size == (32, 32)
    np.testing.assert_allclose(model.mesh.bounds()[0], [-1, -1, 0])
    assert "28 views" in capsys.readouterr().out


def test_eval_prints_and_writes_the_table_and_dt_beats_flat(capture, tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["planar", "eval", str(capture), "--basis", "2,1,1", "--basis", "4,2,2", "--size", "64",
                 "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "DT 4/2/2" in printed and "flat" in printed
    table = json.loads((out / "planar_eval.json").read_text())
    assert table["train"] == 24 and len(table["test"]) == 4
    rows = {r["method"]: r for r in table["methods"]}
    assert list(rows) == ["DT 2/1/1", "DT 4/2/2", "flat"]
    # measured on this set: DT 4/2/2 24.5 dB, DT 2/1/1 24.1 dB, flat 22.9 dB
    assert rows["DT 4/2/2"]["psnr"] > rows["flat"]["psnr"] + 1.0
    assert rows["DT 2/1/1"]["psnr"] > rows["flat"]["psnr"] + 0.6
    assert rows["DT 4/2/2"]["ssim"] > rows["flat"]["ssim"]
    assert rows["flat"]["bytes"] < rows["DT 2/1/1"]["bytes"] < rows["DT 4/2/2"]["bytes"]
    strip = Image.open(out / "planar_views.png")
    assert strip.size == (3 * 160, 3 * 120)
    assert Image.open(out / "planar_eval.png").size[0] > 0


def test_eval_with_holdout_uses_the_rest_for_training(capture, capsys):
    assert main(["planar", "eval", str(capture), "--holdout", "3", "--basis", "2,1,1", "--size", "32"]) == 0
    assert "25 training views, 3 held out" in capsys.readouterr().out


def test_a_photo_without_its_markers_is_named_and_nothing_is_written(capture, tmp_path, run_bad):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "images").mkdir()
    for p in (capture / "images").iterdir():
        (bad / "images" / p.name).write_bytes(p.read_bytes())
    (bad / "cameras.json").write_text((capture / "cameras.json").read_text())
    pixels = np.asarray(Image.open(bad / "images" / "train_004.png")).copy()
    pixels[:, :] = pixels[0, 0]  # background only: no markers at all
    write_png(bad / "images" / "train_004.png", pixels)
    out = tmp_path / "model.glb"
    line = run_bad(["planar", "build", str(bad), "-o", str(out)], out)
    assert "train_004.png" in line and "markers" in line
    line = run_bad(["planar", "eval", str(bad), "--holdout", "2", "-o", str(tmp_path / "ev")],
                   tmp_path / "ev")
    assert "train_004.png" in line
    assert "--holdout" in run_bad(["planar", "eval", str(bad)])  # no split.json in this copy


def test_bad_split_and_options_are_one_line(capture, tmp_path, run_bad):
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"test": ["nope.png"]}))
    assert "nope.png" in run_bad(["planar", "eval", str(capture), "--test", str(split)])
    split.write_text(json.dumps({"train": ["train_000.png", "test_000.png"], "test": ["test_000.png"]}))
    assert "both" in run_bad(["planar", "eval", str(capture), "--test", str(split)])
    assert "--holdout" in run_bad(["planar", "eval", str(capture), "--holdout", "0"])
    assert "nowhere" in run_bad(["planar", "eval", str(tmp_path / "nowhere")])
    out = tmp_path / "m.glb"
    assert "basis" in run_bad(["planar", "build", str(capture), "-o", str(out), "--basis", "40,1,1"], out)
    assert ".glb" in run_bad(["planar", "build", str(capture), "-o", str(tmp_path / "m.txt")])
    assert "train" in run_bad(["planar", "make", str(tmp_path / "few"), "--train", "3"], tmp_path / "few")
