"""`strata sfm` end to end on synthetic and hotel tracks, and its bad-input contract."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.capture.factorization import read_sfm
from strata.capture.tracks import Tracks, write_tracks
from strata.cli import main


def box_tracks(frames=12, points=40, depth=60.0, seed=0) -> Tracks:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-60, 60, (points, 3))
    pts[:, 2] *= depth / 60.0
    rot = Rotation.random(frames, random_state=seed).as_matrix()
    x = rot[:, 0] @ pts.T + 200 + rng.normal(0, 0.3, (frames, points))
    y = rot[:, 1] @ pts.T + 200 + rng.normal(0, 0.3, (frames, points))
    return Tracks(x, y, 400, 400)


def test_sfm_writes_result_and_summary(tmp_path, capsys):
    tracks = box_tracks()
    x = tracks.x.copy()
    y = tracks.y.copy()
    x[3, 5] = y[3, 5] = np.nan  # a lost point is fine
    src = write_tracks(tmp_path / "tracks.json", Tracks(x, y, 400, 400))
    out = tmp_path / "SFM.json"
    assert main(["sfm", str(src), "-o", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "12 frames" in line and "40 points" in line and "40 inliers" in line and "orthonormality" in line
    res = read_sfm(out)
    assert res.model == "orthographic" and res.points.shape == (40, 3) and res.residual_rms < 0.4
    assert f"residual RMS {res.residual_rms:.3f} px" in line


def test_weak_perspective_and_no_robust_flags(tmp_path, capsys):
    src = write_tracks(tmp_path / "tracks.json", box_tracks())
    out = tmp_path / "SFM.json"
    assert main(["sfm", str(src), "-o", str(out), "--weak-perspective", "--no-robust"]) == 0
    assert "weak-perspective" in capsys.readouterr().out
    assert read_sfm(out).model == "weak-perspective"


def test_hotel_mat_file_directly(tmp_path, capsys, hotel_dir):
    mat = hotel_dir / "point_trajectory.mat"
    out = tmp_path / "hotel_sfm.json"
    assert main(["sfm", str(mat), "-o", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "51 frames" in line and "491 points" in line
    assert read_sfm(out).residual_rms < 1.0


def _write_json(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


def _doc(tracks: Tracks) -> dict:
    return {"frames": tracks.frames, "points": tracks.points, "x": tracks.x.tolist(), "y": tracks.y.tolist(),
            "width": 400, "height": 400}


def test_too_few_points(tmp_path, run_bad):
    src = write_tracks(tmp_path / "t.json", box_tracks(points=3))
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "t.json" in err and "points" in err and "at least 4" in err


def test_too_few_frames(tmp_path, run_bad):
    src = write_tracks(tmp_path / "t.json", box_tracks(frames=2))
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "frames" in err and "at least 3" in err


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_position(tmp_path, run_bad, value):
    doc = _doc(box_tracks())
    doc["x"][2][7] = value  # Python's json writes the NaN / Infinity literals, which JSON itself does not have
    src = _write_json(tmp_path / "t.json", doc)
    assert ("NaN" if np.isnan(value) else "Infinity") in src.read_text()
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "t.json" in err and ("NaN" in err or "Infinity" in err or "infinite" in err)


@pytest.mark.parametrize(("edit", "expect"), [
    (lambda d: d.update(width="wide"), "t.json: width: expected a number, got 'wide'"),
    (lambda d: d.update(height=True), "t.json: height: expected a number, got true"),
    (lambda d: d.update(files=5), "t.json: files: expected a list, got 5"),
    (lambda d: d.update(files=["a.png"]), "t.json: files: names 1 frame images for 12 frames"),
    (lambda d: d.update(frames="12"), "t.json: frames: expected a number, got '12'"),
    (lambda d: d["x"][0].__setitem__(3, "12.5"), "t.json: x: expected a list of N × N numbers or null, got '12.5' "
                                                 "at [0][3]"),
    (lambda d: d["y"][1].__setitem__(0, False), "t.json: y: expected a list of N × N numbers or null, got false at "
                                                "[1][0]"),
    (lambda d: d["x"].__setitem__(2, d["x"][2][:-1]), "t.json: x: expected a list of N × N numbers or null, got a "
                                                      "list of 39 at [2]"),
])
def test_untyped_track_file_fields(tmp_path, run_bad, edit, expect):
    doc = _doc(box_tracks())
    edit(doc)
    src = _write_json(tmp_path / "t.json", doc)
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert err.endswith(expect), err


def test_out_of_image_position(tmp_path, run_bad):
    doc = _doc(box_tracks())
    doc["y"][4][9] = 431.0
    src = _write_json(tmp_path / "t.json", doc)
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "x/y[4][9]" in err and "outside" in err


@pytest.mark.parametrize("depth", [0.0, 1e-9])
def test_planar_structure(tmp_path, run_bad, depth):
    src = write_tracks(tmp_path / "flat.json", box_tracks(depth=depth))
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "flat.json" in err and "structure" in err and "planar or collinear" in err


def test_frames_without_model(tmp_path, run_bad):
    src = write_tracks(tmp_path / "t.json", box_tracks())
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json"), "--frames", str(tmp_path)],
                  tmp_path / "SFM.json")
    assert "--model" in err


def test_missing_track_file(tmp_path, run_bad):
    err = run_bad(["sfm", str(tmp_path / "nope.json"), "-o", str(tmp_path / "SFM.json")], tmp_path / "SFM.json")
    assert "nope.json" in err and "not found" in err


def test_frames_and_model_write_a_glb(tmp_path, capsys):
    from strata.core.images import write_png

    tracks = box_tracks(frames=6, points=30)
    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(1)
    for f in range(tracks.frames):
        write_png(frames / f"f{f}.png", rng.integers(0, 256, (400, 400, 3), dtype=np.uint8))
    src = write_tracks(tmp_path / "t.json", tracks)
    out, glb = tmp_path / "SFM.json", tmp_path / "model.glb"
    assert main(["sfm", str(src), "-o", str(out), "--frames", str(frames), "--model", str(glb)]) == 0
    assert "model.glb" in capsys.readouterr().out
    assert glb.read_bytes()[:4] == b"glTF" and out.is_file()


def test_too_few_frame_images(tmp_path, run_bad):
    src = write_tracks(tmp_path / "t.json", box_tracks())
    frames = tmp_path / "frames"
    frames.mkdir()
    err = run_bad(["sfm", str(src), "-o", str(tmp_path / "SFM.json"), "--frames", str(frames), "--model",
                   str(tmp_path / "m.glb")], tmp_path / "SFM.json")
    assert "frames" in err and "0 images for 12" in err
    assert not (tmp_path / "m.glb").exists()


def test_the_camera_model_option_and_the_automatic_choice(tmp_path, capsys):
    src = write_tracks(tmp_path / "tracks.json", box_tracks())
    out = tmp_path / "SFM.json"
    assert main(["sfm", str(src), "-o", str(out)]) == 0
    line = capsys.readouterr().out
    assert "orthographic (chosen by BIC over the other model)" in line and "outlier entries set aside" in line
    assert main(["sfm", str(src), "-o", str(out), "--overwrite", "--camera-model", "weak-perspective"]) == 0
    assert read_sfm(out).model == "weak-perspective" and "chosen by BIC" not in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["sfm", str(src), "-o", str(out), "--camera-model", "affine"])
