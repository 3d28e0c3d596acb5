"""`strata track` end to end on a small synthetic frame folder, and its bad-input contract."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from strata.capture.tracks import read_tracks
from strata.cli import main

W, H = 200, 160


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory):
    """Eight frames of a smooth texture moving (0.6, 0.3) px per frame, named so that name order is wrong."""
    rng = np.random.default_rng(3)
    big = cv2.GaussianBlur(rng.random((260, 300)).astype(np.float32), (0, 0), 2.0)
    big = ((big - big.min()) / np.ptp(big) * 255).astype(np.uint8)
    folder = tmp_path_factory.mktemp("frames")
    for k in range(8):
        m = np.array([[1.0, 0, -40 + 0.6 * k], [0, 1, -40 + 0.3 * k]])
        frame = cv2.warpAffine(big, m, (W, H), flags=cv2.INTER_CUBIC)
        cv2.imwrite(str(folder / f"f.seq{k}.png"), cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    return folder


def test_track_proposes_features_and_writes_a_readable_track_file(frames_dir, tmp_path, capsys):
    out = tmp_path / "tracks.json"
    assert main(["track", str(frames_dir), "-o", str(out), "--max-points", "60"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "8 frames" in line and "survive to the last frame" in line and "forward–backward" in line
    tracks = read_tracks(out)
    assert tracks.frames == 8 and 40 <= tracks.points <= 60 and (tracks.width, tracks.height) == (W, H)
    assert [f.rsplit("seq", 1)[1] for f in tracks.files] == [f"{k}.png" for k in range(8)]
    step = np.nanmedian(np.diff(tracks.x, axis=0)), np.nanmedian(np.diff(tracks.y, axis=0))
    np.testing.assert_allclose(step, (0.6, 0.3), atol=0.05)


def test_user_points_and_a_frame_range(frames_dir, tmp_path, capsys):
    pts = tmp_path / "points.json"
    chosen = [[50.0, 40.0], [100.5, 80.25], [150, 120], [60, 110], [140, 50]]
    pts.write_text(json.dumps(chosen))
    out = tmp_path / "tracks.json"
    assert main(["track", str(frames_dir), "-o", str(out), "--points", str(pts), "--frames", "2:7"]) == 0
    assert "5 frames, 5 points" in capsys.readouterr().out
    tracks = read_tracks(out)
    np.testing.assert_allclose(np.c_[tracks.x[0], tracks.y[0]], chosen, atol=1e-3)
    np.testing.assert_allclose(tracks.x[-1] - tracks.x[0], 4 * 0.6, atol=0.15)
    assert tracks.files[0].endswith("f.seq2.png")


def test_bad_input(frames_dir, tmp_path, run_bad):
    out = tmp_path / "tracks.json"
    assert "no such folder" in run_bad(["track", str(tmp_path / "nope"), "-o", str(out)], out)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no image files" in run_bad(["track", str(empty), "-o", str(out)], out)
    assert "at least 3 frames" in run_bad(["track", str(frames_dir), "-o", str(out), "--frames", "0:2"], out)
    assert "START:STOP" in run_bad(["track", str(frames_dir), "-o", str(out), "--frames", "three"], out)
    pts = tmp_path / "points.json"
    for doc, message in (({"x": 1}, "list of N × 2 numbers"), ([[1, 2], [3]], "got a list of 1 at [1]"),
                         ([[1, 2], [3, "a"], [4, 5], [6, 7]], "got 'a' at [1][1]"), ([[1, 2]] * 2, "at least 4")):
        pts.write_text(json.dumps(doc))
        assert message in run_bad(["track", str(frames_dir), "-o", str(out), "--points", str(pts)], out)
    pts.write_text(json.dumps([[10, 10], [20, 20], [W + 5, 10], [30, 30]]))
    err = run_bad(["track", str(frames_dir), "-o", str(out), "--points", str(pts)], out)
    assert "points[2]" in err and "outside" in err and str(pts) in err
    pts.write_text("[[1, 2],")
    assert "not valid JSON" in run_bad(["track", str(frames_dir), "-o", str(out), "--points", str(pts)], out)
    assert "not found" in run_bad(["track", str(frames_dir), "-o", str(out), "--points", str(tmp_path / "x.json")],
                                  out)
    assert "positive" in run_bad(["track", str(frames_dir), "-o", str(out), "--fb-threshold", "0"], out)
    blank = tmp_path / "blank"
    blank.mkdir()
    for k in range(4):
        cv2.imwrite(str(blank / f"{k}.png"), np.full((40, 40), 128, np.uint8))
    assert "tracked beyond the first frame" in run_bad(["track", str(blank), "-o", str(out)], out)
