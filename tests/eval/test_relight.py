"""Relighting evaluation: held-out lights on a synthetic Lambertian relief and on the UW photographs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures.lit_captures import relief_capture, write_lit_capture

from strata.capture.formats import load_capture
from strata.cli import main
from strata.core.images import write_png
from strata.eval.relight import (
    DEFAULT_BASES,
    auto_dynamic_texture_method,
    baseline_methods,
    dynamic_texture_method,
    evaluate_relighting,
    folds,
)


def test_dynamic_texture_relights_held_out_lights_as_well_as_ptm():
    photos, lights = relief_capture()
    mask = np.ones(photos[0].shape[:2], dtype=bool)
    methods = [dynamic_texture_method((1, 1, 1)), dynamic_texture_method((4, 3, 3)), *baseline_methods()[:2]]
    rows = {r["method"]: r for r in evaluate_relighting(photos, lights, mask, holdout=4, methods=methods)}
    assert rows["DT 4/3/3"]["psnr"] > rows["DT 1/1/1"]["psnr"] + 10
    assert rows["DT 4/3/3"]["psnr"] > 40 and rows["PTM (LRGB)"]["psnr"] > 40
    assert rows["DT 4/3/3"]["psnr"] >= rows["PTM (LRGB)"]["psnr"]
    assert all(r["held_out"] == 16 for r in rows.values())


def test_the_automatic_basis_stays_within_its_budget_and_reports_its_choice():
    photos, lights = relief_capture(count=16, size=48)
    mask = np.ones(photos[0].shape[:2], dtype=bool)
    reports = []
    methods = [auto_dynamic_texture_method(9.0, reports=reports), dynamic_texture_method((3, 1, 1), "rbf")]
    auto, old = evaluate_relighting(photos, lights, mask, holdout=4, methods=methods)
    assert auto["method"] == "DT auto ≤9" and old["method"] == "DT 3/1/1 rbf"
    assert auto["bytes_per_pixel"] <= 9.0 and len(reports) == 4
    assert all(r.auto_basis and r.validated and r.bytes_per_pixel <= 9.0 for r in reports)
    assert auto["psnr"] > 30  # measured 31.7 (3/1/0; 3/1/1 gives 34.1 but takes 9.5 B/px, 2/1/1 28.2)


def test_folds_hold_out_every_image_once():
    parts = folds(12, 5)
    assert sorted(np.concatenate(parts).tolist()) == list(range(12))
    assert max(len(p) for p in parts) <= 5


def test_cli_writes_table_and_plot(tmp_path, capsys):
    photos, lights = relief_capture(count=12, size=24)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    out = tmp_path / "out"
    assert main(["relight", "eval", str(capture), "--holdout", "3", "-o", str(out)]) == 0
    rows = json.loads((out / "relight_eval.json").read_text())
    assert len(rows) == len(DEFAULT_BASES) + 5  # DT auto, the fixed bases, 2 PTMs, 2 HSHs
    assert (out / "relight_eval.png").stat().st_size > 1000
    assert "PSNR" in capsys.readouterr().out


def test_cli_rejects_a_capture_without_lights_and_a_bad_holdout(tmp_path, capsys):
    photos, lights = relief_capture(count=6, size=16)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    assert main(["relight", "eval", str(capture), "--holdout", "6"]) == 2
    assert "--holdout" in capsys.readouterr().err
    (capture / "lights.json").unlink()
    assert main(["relight", "eval", str(capture)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lights" in err[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["buddha", "gray"])
def test_uw_leave_one_out_dynamic_texture_beats_ptm_at_fewer_bytes(uw_dir, name):
    capture = load_capture(uw_dir / name)
    photos = [capture.image(i)[..., :3] for i in range(len(capture))]
    lights = np.array([light.direction for light in capture.lights])
    methods = [auto_dynamic_texture_method(9.0), baseline_methods()[1]]
    auto, ptm = evaluate_relighting(photos, lights, capture.mask(0), 1, methods)
    # measured: buddha 29.72 against 28.90, gray 32.80 against 31.03 (issue 13's target: PTM + 0.5 dB)
    assert auto["bytes_per_pixel"] <= ptm["bytes_per_pixel"] and auto["psnr"] >= ptm["psnr"] + 0.5


def test_build_then_render_one_light_and_a_lights_file(tmp_path, capsys):
    photos, lights = relief_capture(count=12, size=24)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    model = tmp_path / "m.glb"
    assert main(["relight", "build", str(capture), "-o", str(model), "--basis", "6,3,3"]) == 0
    assert main(["relight", "render", str(model), "--light", "0.3,-0.2,-0.9", "-o", str(tmp_path / "one.png")]) == 0
    assert main(["relight", "render", str(model), "--lights", str(capture / "lights.json"), "-o",
                 str(tmp_path / "all")]) == 0
    rendered = sorted(p.name for p in (tmp_path / "all").iterdir() if p.name != ".strata-output.json")
    assert rendered == sorted(p.name for p in (capture / "images").iterdir())
    from strata.core.images import read_image
    from strata.eval.relight import psnr

    again = read_image(tmp_path / "all" / "img03.png")[..., :3]
    assert psnr(again, photos[3], np.ones(photos[3].shape[:2], dtype=bool)) > 30  # a training light
    capsys.readouterr()
    assert main(["relight", "render", str(model), "--light", "0,0,1", "-o", str(tmp_path / "behind.png")]) == 2
    assert "behind" in capsys.readouterr().err and not (tmp_path / "behind.png").exists()
    assert main(["relight", "build", str(capture), "-o", str(tmp_path / "m2.glb"), "--basis", "12,1,1"]) == 2


@pytest.mark.parametrize("case", ["non-unit", "below", "size", "black", "sphere"])
def test_bad_relighting_input_gives_one_line_and_no_model(tmp_path, capsys, case):
    photos, lights = relief_capture(count=8, size=16)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    entries = json.loads((capture / "lights.json").read_text())
    extra = []
    if case == "non-unit":
        entries[2]["direction"] = [0.5, -0.5, -0.5]
    elif case == "below":
        entries[3]["direction"] = [0.0, -0.6, 0.8]
    elif case == "size":
        write_png(capture / "images" / "img04.png", np.zeros((16, 18, 3), dtype=np.uint8) + 90)
    elif case == "black":
        write_png(capture / "images" / "img05.png", np.zeros((16, 16, 3), dtype=np.uint8))
    else:
        extra = ["--sphere", "chrome:14,8,6"]
    (capture / "lights.json").write_text(json.dumps(entries))
    out = tmp_path / "m.glb"
    assert main(["relight", "build", str(capture), "-o", str(out), "--basis", "2,1,1", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists()
    expected = {"non-unit": "img02.png.direction", "below": "img03.png.direction", "size": "img04.png",
                "black": "all black", "sphere": "circle.cx"}[case]
    assert expected in err[0]


@pytest.mark.parametrize("kind", ["chrome", "matte"])
def test_lights_estimated_from_a_sphere_in_view_relight_as_well_as_the_true_ones(tmp_path, capsys, kind):
    from strata.synthetic.light_stage import write_light_stage_capture

    capture = write_light_stage_capture(tmp_path / "stage", train=14, test=2)
    circle = json.loads((capture / "light_stage.json").read_text())["spheres"][kind]
    sphere = f"{kind}:{circle['cx']},{circle['cy']},{circle['r']}"
    assert main(["relight", "eval", str(capture), "--holdout", "4", "-o", str(tmp_path / "true")]) == 0
    assert main(["relight", "eval", str(capture), "--holdout", "4", "--sphere", sphere, "-o",
                 str(tmp_path / "est")]) == 0
    true = {r["method"]: r["psnr"] for r in json.loads((tmp_path / "true" / "relight_eval.json").read_text())}
    est = {r["method"]: r["psnr"] for r in json.loads((tmp_path / "est" / "relight_eval.json").read_text())}
    assert abs(est["DT 6/2/2"] - true["DT 6/2/2"]) < 0.5
