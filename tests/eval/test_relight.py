"""Relighting evaluation: held-out lights on a synthetic Lambertian relief and on the UW photographs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.capture.camera import intrinsics
from strata.capture.formats import load_capture
from strata.capture.images import write_png
from strata.cli import main
from strata.colour import linear_to_srgb8
from strata.eval.relight import DEFAULT_BASES, baseline_methods, dynamic_texture_method, evaluate_relighting, folds


def relief_capture(count: int = 16, size: int = 32, seed: int = 0):
    """A bumpy Lambertian relief with a smoothly varying albedo under ``count`` lights on the upper hemisphere."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    height = 0.08 * np.sin(9 * x) * np.cos(7 * y)
    gy, gx = np.gradient(height, 1 / size)
    normals = np.dstack([-gx, gy, np.ones_like(gx)])  # surface frame: x right, y up, z toward the camera
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    albedo = np.dstack([0.2 + 0.5 * x, 0.5 - 0.2 * y, 0.7 - 0.5 * x])
    elevation = rng.uniform(np.radians(25), np.radians(80), count)
    azimuth = rng.uniform(0, 2 * np.pi, count)
    surface = np.stack([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation),
                        np.sin(elevation)], 1)
    photos = [linear_to_srgb8(albedo * (0.05 + np.clip(normals @ light, 0, None))[..., None]) for light in surface]
    return photos, surface * np.array([1.0, -1.0, -1.0])  # lights in the brief's camera frame


def test_dynamic_texture_relights_held_out_lights_as_well_as_ptm():
    photos, lights = relief_capture()
    mask = np.ones(photos[0].shape[:2], dtype=bool)
    methods = [dynamic_texture_method((1, 1, 1)), dynamic_texture_method((4, 3, 3)), *baseline_methods()[:2]]
    rows = {r["method"]: r for r in evaluate_relighting(photos, lights, mask, holdout=4, methods=methods)}
    assert rows["DT 4/3/3"]["psnr"] > rows["DT 1/1/1"]["psnr"] + 10
    assert rows["DT 4/3/3"]["psnr"] > 40 and rows["PTM (LRGB)"]["psnr"] > 40
    assert rows["DT 4/3/3"]["psnr"] >= rows["PTM (LRGB)"]["psnr"]
    assert all(r["held_out"] == 16 for r in rows.values())


def test_folds_hold_out_every_image_once():
    parts = folds(12, 5)
    assert sorted(np.concatenate(parts).tolist()) == list(range(12))
    assert max(len(p) for p in parts) <= 5


def write_lit_capture(folder, photos, lights):
    (folder / "images").mkdir(parents=True)
    cams, entries = [], []
    h, w = photos[0].shape[:2]
    for i, (p, light) in enumerate(zip(photos, lights, strict=True)):
        name = f"img{i:02d}.png"
        write_png(folder / "images" / name, p)
        cams.append({"file": name, "K": intrinsics(w, w, h).tolist(), "R": np.eye(3).tolist(), "t": [0, 0, 0],
                     "width": w, "height": h})
        entries.append({"file": name, "direction": light.tolist(), "intensity": 1.0})
    (folder / "cameras.json").write_text(json.dumps(cams))
    (folder / "lights.json").write_text(json.dumps(entries))
    return folder


def test_cli_writes_table_and_plot(tmp_path, capsys):
    photos, lights = relief_capture(count=12, size=24)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    out = tmp_path / "out"
    assert main(["relight", "eval", str(capture), "--holdout", "3", "-o", str(out)]) == 0
    rows = json.loads((out / "relight_eval.json").read_text())
    assert len(rows) == len(DEFAULT_BASES) + 4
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
def test_uw_leave_one_out_dynamic_texture_matches_ptm_at_fewer_bytes(uw_dir, name):
    capture = load_capture(uw_dir / name)
    photos = [capture.image(i)[..., :3] for i in range(len(capture))]
    lights = np.array([light.direction for light in capture.lights])
    methods = [dynamic_texture_method((3, 2, 2)), dynamic_texture_method((6, 2, 2)), baseline_methods()[1]]
    rows = {r["method"]: r for r in evaluate_relighting(photos, lights, capture.mask(0), 1, methods)}
    ptm = rows["PTM (LRGB)"]
    best = max((r for r in rows.values() if r["method"].startswith("DT") and
                r["bytes_per_pixel"] <= ptm["bytes_per_pixel"]), key=lambda r: r["psnr"])
    assert best["psnr"] >= ptm["psnr"]
