"""The track editor: its state machine driven without a window, and a real window under Xvfb."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from strata.apps.track_editor.state import (
    KEYS,
    EditorInput,
    TrackEditorState,
    fit_viewport,
    frame_number,
    window_to_image,
)
from strata.apps.track_editor.window import load_frame
from strata.capture.tracks import Tracks, read_tracks, write_tracks
from strata.core.errors import InputError
from strata.model import triangulation as tri

SIZE = (128, 96)
#: a 4×3 grid of points (20 px apart) and a centre-ish extra, moving 3 px right and 1 px down per frame
GRID = np.array([[24.0 + 20 * i, 20.0 + 20 * j] for j in range(3) for i in range(4)])
FRAMES = 5


def synthetic_tracks() -> Tracks:
    k = np.arange(FRAMES)[:, None]
    x, y = GRID[None, :, 0] + 3.0 * k, GRID[None, :, 1] + 1.0 * k
    x[3, 5] = y[3, 5] = np.nan  # point 5 is lost in frame 3
    return Tracks(x, y, *SIZE)


def editor() -> TrackEditorState:
    tracks = synthetic_tracks()
    return TrackEditorState(tracks, tri.delaunay(tracks))


def test_selecting_picks_the_nearest_point_tracked_in_this_frame():
    s = editor()
    assert s.select_nearest(GRID[6, 0] + 2, GRID[6, 1] - 3) == 6
    s.set_frame(3)
    # point 5 is lost in frame 3: a click on it picks nothing (its neighbours are 20 px away)
    assert s.select_nearest(GRID[5, 0] + 9, GRID[5, 1] + 3, radius=8) is None
    assert s.selected is None and "no point" in s.message
    assert s.select_nearest(GRID[5, 0] + 9 + 20, GRID[5, 1] + 3) == 6
    assert s.clicked == [6]
    s.step_frame(10)
    assert s.frame == FRAMES - 1
    s.step_frame(-99)
    assert s.frame == 0


def test_deleting_a_track_removes_its_triangles_and_renumbers():
    s = editor()
    before = s.faces.copy()
    using = int((before == 5).any(axis=1).sum())
    assert using == 6  # an interior grid point has six triangles
    s.select_nearest(*GRID[5])
    s.select_nearest(*GRID[9])
    assert s.clicked == [5, 9]
    s.select_nearest(*GRID[5])
    assert s.delete_selected()
    assert s.tracks.points == len(GRID) - 1 and len(s.faces) == len(before) - using
    assert not (s.faces == 11).any()  # renumbered to 0..10
    np.testing.assert_array_equal(s.tracks.x[:, 5], synthetic_tracks().x[:, 6])
    assert s.clicked == [8] and s.selected is None and s.modified
    assert not s.delete_selected() and "select a point" in s.message


def test_dragging_moves_the_point_in_the_current_frame_only():
    s = editor()
    s.set_frame(2)
    s.select_nearest(*s.positions()[4])
    assert s.move_selected(50.0, 60.0)
    original = synthetic_tracks()
    assert (s.tracks.x[2, 4], s.tracks.y[2, 4]) == (50.0, 60.0)
    changed = (s.tracks.x != original.x) & np.isfinite(original.x)
    assert np.argwhere(changed).tolist() == [[2, 4]]
    # clamped into the frame
    s.move_selected(500.0, -40.0)
    assert (s.tracks.x[2, 4], s.tracks.y[2, 4]) == (SIZE[0] - 0.5, -0.5)
    # a point lost in this frame cannot be dragged
    s.select_nearest(*s.positions()[5])
    s.set_frame(3)
    assert not s.move_selected(10.0, 10.0) and "lost in frame 3" in s.message


def test_flip_add_and_delete_triangles():
    s = editor()
    n = len(s.faces)
    edge = tri.nearest_edge(s.faces, s.mesh_positions(), *((GRID[5] + GRID[10]) / 2))
    assert s.flip_nearest(*((GRID[5] + GRID[10]) / 2))
    assert len(s.faces) == n and edge not in _edges(s.faces)
    # a boundary edge is refused and nothing changes
    faces = s.faces.copy()
    assert not s.flip_nearest(GRID[0, 0] + 10, GRID[0, 1] - 5)
    assert "boundary" in s.message
    np.testing.assert_array_equal(s.faces, faces)
    # delete the triangle under a click with T held, then add it back from three clicks
    inside = GRID[[0, 1, 4]].mean(axis=0) + np.array([2.0, -2.0])
    f = s.select_triangle(*inside)
    corners = set(s.faces[f].tolist())
    assert s.delete_selected_triangle() and len(s.faces) == n - 1
    assert s.select_triangle(*inside) is None
    for p in sorted(corners):
        s.select_nearest(*s.positions()[p])
    assert s.add_from_clicks() and len(s.faces) == n
    assert set(s.faces[-1].tolist()) == corners and s.clicked == []
    assert not s.add_from_clicks() and "0 so far" in s.message
    # adding it again is refused
    for p in sorted(corners):
        s.select_nearest(*s.positions()[p])
    assert not s.add_from_clicks() and "already a triangle" in s.message


def _edges(faces):
    return {(min(a, b), max(a, b)) for f in faces.tolist() for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}


def test_save_writes_what_read_back_gives(tmp_path):
    s = editor()
    s.select_nearest(*GRID[5])
    s.delete_selected()
    s.select_nearest(*GRID[0])
    s.move_selected(30.25, 21.5)
    out, faces_out = s.save(tmp_path / "edited.json", tmp_path / "edited.faces.json")
    back = read_tracks(out)
    np.testing.assert_allclose(back.x, s.tracks.x, equal_nan=True)
    np.testing.assert_allclose(back.y, s.tracks.y, equal_nan=True)
    assert (back.width, back.height) == SIZE
    np.testing.assert_array_equal(tri.read_faces(faces_out, back.points), s.faces)
    assert not s.modified and "saved" in s.message


def test_status_line_and_draw_lists():
    s = editor()
    s.set_frame(3)
    s.select_nearest(*s.positions()[6])
    status = s.status()
    assert "frame 3/5" in status and "11/12 points" in status and "selected 6" in status
    assert f"{len(s.faces)} triangles" in status
    markers = s.marker_vertices()
    assert len(markers) == 11 + 1  # the lost point hidden, the selected drawn again on top
    np.testing.assert_allclose(markers[-1, :2], s.positions()[6])
    lines = s.line_vertices()
    # edges without the lost point, plus the selected track's trail (4 segments)
    visible_edges = [e for e in _edges(s.faces) if 5 not in e]
    assert len(lines) == 2 * (len(visible_edges) + 4)
    s.toggle_mesh_positions()
    assert len(s.line_vertices()) == 2 * (len(_edges(s.faces)) + 4)


def test_rerun_without_the_factorization_says_so(monkeypatch):
    monkeypatch.setitem(sys.modules, "strata.capture.factorization", None)  # import then raises ImportError
    s = editor()
    assert not s.rerun()
    assert s.message == "factorization not available" and "factorization not available" in s.status()


def test_rerun_reports_the_reprojection_residual():
    pytest.importorskip("strata.capture.factorization", reason="strata.capture.factorization not written yet")
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (30, 3))
    x, y = [], []
    for k in range(10):  # orthographic views turning about a tilted axis
        R = Rotation.from_rotvec(0.06 * k * np.array([0.3, 1.0, 0.2])).as_matrix()
        p = 30.0 * (X @ R[:2].T) + np.array([64.0, 48.0])
        x.append(p[:, 0])
        y.append(p[:, 1])
    x, y = np.array(x), np.array(y)
    x[:, 7] += np.linspace(0.0, 8.0, 10)  # one track drifting off its point
    tracks = Tracks(x, y, *SIZE)
    s = TrackEditorState(tracks, tri.delaunay(tracks))
    assert s.rerun(), s.message
    assert s.residual_rms is not None and f"rms {s.residual_rms:.3f} px" in s.status()
    assert int(np.nanargmax(s.residuals)) == 7
    good = np.delete(np.arange(30), 7)
    assert np.nanmax(s.residuals[good]) < s.residuals[7] / 3
    px, py = s.reprojection
    np.testing.assert_allclose(px[:, good], x[:, good], atol=1.0)
    np.testing.assert_allclose(py[:, good], y[:, good], atol=1.0)
    s.toggle_residual_colours()
    colours = s.marker_vertices()[-30:, 2:5]
    assert colours[7, 0] > colours[good, 0].max()  # the drifting track is the reddest
    s.select_nearest(*s.positions()[7])
    s.delete_selected()
    assert "stale" in s.status() and len(s.residuals) == 29
    assert s.rerun() and "stale" not in s.status()
    assert s.residual_rms < 0.01 and np.nanmax(s.residuals) < 0.01  # the rest is exactly orthographic


def test_window_events_map_to_the_actions(tmp_path):
    s = editor()
    controls = EditorInput(s, tmp_path / "out.json", tmp_path / "out.faces.json")
    # a press 3 px off point 6 grabs it; dragging moves it by the pointer's motion, in this frame only
    controls.key("RIGHT")
    assert s.frame == 1
    x0, y0 = s.positions()[6]
    controls.press(x0 + 3, y0, radius=8)
    assert s.selected == 6
    controls.drag(x0 + 13, y0 + 5)
    assert tuple(s.positions()[6]) == (x0 + 10, y0 + 5)
    controls.release()
    controls.drag(0.0, 0.0)  # not grabbed: nothing moves
    assert tuple(s.positions()[6]) == (x0 + 10, y0 + 5)
    assert s.tracks.x[0, 6] == GRID[6, 0]
    # T held: the press selects a triangle and grabs nothing
    controls.press(*(GRID[[0, 1, 4]].mean(axis=0) + np.array([2.0, -1.0])), triangle=True)
    assert s.selected_triangle is not None and controls.grab is None
    n = len(s.faces)
    controls.key("X")
    assert len(s.faces) == n - 1
    controls.press(*s.positions()[6])
    controls.key("DELETE")
    assert s.tracks.points == len(GRID) - 1
    controls.scroll(-1.0)
    assert s.frame == 2
    controls.scroll(+1.0)
    assert s.frame == 1
    controls.key("END")
    assert s.frame == FRAMES - 1
    assert controls.key("S") is None and (tmp_path / "out.json").exists()
    assert read_tracks(tmp_path / "out.json").points == len(GRID) - 1
    assert tri.read_faces(tmp_path / "out.faces.json", len(GRID) - 1).shape == s.faces.shape
    assert controls.key("Q") == "quit" and controls.key("ESCAPE") == "quit" and controls.key("P") == "screenshot"
    assert controls.key("Z") is None
    for name in KEYS:  # every key the window maps names a real GLFW key
        import glfw

        assert isinstance(getattr(glfw, f"KEY_{name}"), int)


def test_viewport_mapping_round_trips():
    assert fit_viewport((100, 50), (200, 200)) == (0, 50, 200, 100)
    vp = fit_viewport((128, 96), (300, 200))
    x, y = window_to_image(vp[0] + 0.5 * vp[2] / 128, (200 - vp[1] - vp[3]) + 0.5 * vp[3] / 96, vp, (300, 200),
                           (128, 96))
    assert (x, y) == pytest.approx((0.0, 0.0))
    assert window_to_image(64.0, 48.0, (0, 0, 128, 96), (128, 96), (128, 96)) == (63.5, 47.5)


def test_frames_sort_by_number_and_sizes_are_checked(tmp_path):
    names = [Path(f"hotel.seq{k}.png") for k in (10, 2, 0, 1)]
    assert [p.name for p in sorted(names, key=frame_number)] == [f"hotel.seq{k}.png" for k in (0, 1, 2, 10)]
    odd = [Path(n) for n in ("f3²1.png", "f2.png", "f٣.png", "f1²2.png")]  # "²" is a digit int() refuses; ٣ is 3
    assert [p.name for p in sorted(odd, key=frame_number)] == ["f1²2.png", "f2.png", "f٣.png", "f3²1.png"]
    Image.fromarray(np.zeros((10, 12), np.uint8)).save(tmp_path / "f.png")
    assert load_frame(tmp_path / "f.png", (12, 10)).shape == (10, 12, 3)
    with pytest.raises(InputError, match="is 12×10"):
        load_frame(tmp_path / "f.png", (10, 12))


def write_synthetic(folder: Path) -> Path:
    folder.mkdir()
    rng = np.random.default_rng(0)
    for k in range(FRAMES):
        level = 60 + 20 * k  # each frame its own grey, so the test sees which frame is drawn
        noise = rng.integers(-3, 4, (SIZE[1], SIZE[0]))
        Image.fromarray(np.clip(level + noise, 0, 255).astype(np.uint8)).save(folder / f"frame{k}.png")
    return write_tracks(folder.parent / "tracks.json", synthetic_tracks())


def test_cli_refuses_bad_frames(tmp_path, run_bad):
    tracks = write_synthetic(tmp_path / "frames")
    (tmp_path / "few").mkdir()
    line = run_bad(["edit-tracks", str(tracks), "--frames", str(tmp_path / "few")])
    assert "holds 0 images but the tracks have 5 frames" in line
    line = run_bad(["edit-tracks", str(tracks), "--frames", str(tmp_path / "frames"), "--start", "5"])
    assert "--start" in line
    faces = tri.write_faces(tmp_path / "faces.json", np.array([[0, 1, 4]]), 5)  # for 5 points, not 12
    line = run_bad(["edit-tracks", str(tracks), "--frames", str(tmp_path / "frames"), "--faces", str(faces)])
    assert "says 5 but the tracks have 12" in line


@pytest.fixture
def run_bad(capsys):
    from strata.cli import main

    def run(argv):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        return err[0]

    return run


@pytest.mark.gpu
@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb (apt-get install xvfb; .ci/run installs it)")
def test_the_window_draws_markers_where_the_tracks_are(tmp_path):
    tracks = write_synthetic(tmp_path / "frames")
    shot = tmp_path / "shot.png"
    start = 2
    result = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "strata",
                             "edit-tracks", str(tracks), "--frames", str(tmp_path / "frames"), "--start", str(start),
                             "--size", f"{SIZE[0]}x{SIZE[1]}", "--frames-to-draw", "3", "--screenshot", str(shot)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    window = np.asarray(Image.open(shot)).astype(int)
    assert window.shape == (SIZE[1], SIZE[0], 3)
    frame = np.asarray(Image.open(tmp_path / "frames" / f"frame{start}.png")).astype(int)
    t = synthetic_tracks()
    for p in range(t.points):
        col, row = round(t.x[start, p]), round(t.y[start, p])
        r, g, b = window[row, col]
        assert g > 200 and r < 100 and b < 100, (p, window[row, col])  # the green marker
        assert abs(g - frame[row, col]) > 100
    # away from markers and edges (outside the grid's hull) the window shows the dimmed frame
    corner = window[2:10, 2:10]
    np.testing.assert_allclose(corner.mean(axis=(0, 1)), 0.8 * frame[2:10, 2:10].mean(), atol=2.0)
    assert np.ptp(corner.mean(axis=(0, 1))) < 1.0


@pytest.mark.gpu
@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb (apt-get install xvfb; .ci/run installs it)")
def test_the_window_on_the_hotel_tracks_shows_frame_50_and_every_track(tmp_path, hotel_dir):
    from strata.capture.tracks import hotel_tracks

    shot = tmp_path / "hotel.png"
    result = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "strata",
                             "edit-tracks", str(hotel_dir / "point_trajectory.mat"),
                             "--frames", str(hotel_dir / "hotel"),
                             "--start", "50", "--frames-to-draw", "2", "--screenshot", str(shot)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "using the first 51 of the 101 images" in result.stdout
    window = np.asarray(Image.open(shot)).astype(int)
    tracks = hotel_tracks(hotel_dir / "point_trajectory.mat")
    cols, rows = np.round(tracks.x[50]).astype(int), np.round(tracks.y[50]).astype(int)
    centres = window[rows, cols]
    green = (centres[:, 1] > 200) & (centres[:, 0] < 100) & (centres[:, 2] < 100)
    rim = (centres == 0).all(axis=1)  # where a neighbour's marker overlaps, its black rim
    assert (green | rim).all() and green.mean() > 0.9, (green.mean(), rim.mean())
    # outside the tracks' hull the window is hotel.seq50 dimmed — not seq53 (50th by name)
    frame = np.asarray(Image.open(hotel_dir / "hotel" / "hotel.seq50.png")).astype(float)
    other = np.asarray(Image.open(hotel_dir / "hotel" / "hotel.seq53.png")).astype(float)
    region = (slice(300, 480), slice(0, 110))  # the textured floor left of the hotel
    right = np.abs(window[region][..., 0] - 0.8 * frame[region]).mean()
    wrong = np.abs(window[region][..., 0] - 0.8 * other[region]).mean()
    assert right < 0.6 and wrong > 4 * right, (right, wrong)
