"""The tracks' triangulation: Delaunay of the mean positions with boundary slivers peeled, and the edits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from strata.capture.tracks import Tracks
from strata.core.errors import InputError
from strata.model import triangulation as tri


def still(points: np.ndarray, frames: int = 4, shift: float = 0.0) -> Tracks:
    """Tracks of ``points`` (N, 2), each frame shifted by ``shift`` px in x."""
    points = np.asarray(points, np.float64)
    dx = shift * np.arange(frames)[:, None]
    return Tracks(points[None, :, 0] + dx, np.repeat(points[None, :, 1], frames, axis=0))


SQUARE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])


def square_faces() -> np.ndarray:
    return np.array([[0, 1, 2], [0, 2, 3]])


def edges(faces: np.ndarray) -> set[tuple[int, int]]:
    return {(min(a, b), max(a, b)) for f in faces.tolist() for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}


def test_mean_positions_average_only_the_frames_where_a_point_is_seen():
    x = np.array([[1.0, 5.0], [3.0, np.nan], [5.0, 7.0]])
    y = np.array([[0.0, 1.0], [2.0, np.nan], [4.0, 3.0]])
    pos = tri.mean_positions(Tracks(x, y))
    assert pos.tolist() == [[3.0, 2.0], [6.0, 2.0]]


def test_delaunay_keeps_scipys_triangles_but_the_boundary_slivers():
    rng = np.random.default_rng(1)
    grid = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0)), -1).reshape(-1, 2)
    pts = grid * 20 + rng.uniform(-3, 3, grid.shape)  # the jagged outline makes hull slivers
    tracks = still(pts, shift=2.0)
    faces = tri.delaunay(tracks)
    pos = tri.mean_positions(tracks)
    np.testing.assert_allclose(pos, pts + np.array([3.0, 0.0]))
    assert (tri.signed_area2(pos, faces) > 0).all()
    full = {tuple(sorted(s)) for s in Delaunay(pts).simplices.tolist()}
    got = {tuple(sorted(f)) for f in faces.tolist()}
    assert got < full
    dropped = np.array(sorted(full - got))
    assert (tri.min_angles(pts, dropped) < tri.MIN_BOUNDARY_ANGLE).all()
    assert tri.min_angles(pos, faces[tri.boundary_faces(faces)]).min() >= tri.MIN_BOUNDARY_ANGLE
    # every triangle of the grid's interior points is kept
    inner = {i for i, (gx, gy) in enumerate(grid) if 0 < gx < 5 and 0 < gy < 4}
    assert {t for t in full if set(t) <= inner} <= got
    assert len([t for t in got if set(t) <= inner]) == 2 * 3 * 2


def test_delaunay_peels_exactly_the_sliver():
    # point 5 sits 2 px inside the bottom edge 0–1: the Delaunay triangle 0, 1, 5 has 2.3° corners
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0], [50.0, 50.0], [50.0, 2.0]])
    full = {tuple(sorted(s)) for s in Delaunay(pts).simplices.tolist()}
    faces = tri.delaunay(still(pts))
    assert full - {tuple(sorted(f)) for f in faces.tolist()} == {(0, 1, 5)}
    assert len(faces) == len(full) - 1
    # with peeling off, the sliver is kept
    assert len(tri.delaunay(still(pts), min_boundary_angle=0.0)) == len(full)


def test_delaunay_refuses_collinear_points():
    with pytest.raises(InputError, match="collinear"):
        tri.delaunay(still(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])))


def test_delete_triangle():
    faces = square_faces()
    assert tri.delete_triangle(faces, 0).tolist() == [[0, 2, 3]]
    with pytest.raises(InputError, match="not a triangle index"):
        tri.delete_triangle(faces, 2)
    with pytest.raises(InputError, match="no triangles"):
        tri.delete_triangle(np.zeros((0, 3), int), 0)


def test_add_triangle_orients_and_refuses_bad_ones():
    pos = np.vstack([SQUARE, [[20.0, 5.0], [5.0, 0.0], [np.nan, np.nan]]])
    faces = tri.add_triangle(square_faces(), 2, 4, 1, pos)
    assert len(faces) == 3 and set(faces[2]) == {1, 2, 4}
    assert tri.signed_area2(pos, faces[2:])[0] > 0
    for args, message in (((0, 2, 1), "already a triangle"), ((0, 1, 5), "zero area"), ((0, 0, 1), "three different"),
                          ((0, 1, 9), "not a point index"), ((0, 1, 6), "no position"),
                          ((0, 2, 4), "edge 0–2 already borders two")):
        with pytest.raises(InputError, match=message):
            tri.add_triangle(square_faces(), *args, pos)


def test_flip_edge_swaps_the_diagonal():
    pos = SQUARE
    faces = tri.flip_edge(square_faces(), 0, 2, pos)
    assert edges(faces) == {(0, 1), (1, 2), (2, 3), (0, 3), (1, 3)}
    assert (tri.signed_area2(pos, faces) > 0).all()
    assert {tuple(sorted(f)) for f in faces.tolist()} == {(0, 1, 3), (1, 2, 3)}
    # flipping back restores the original triangles
    back = tri.flip_edge(faces, 3, 1, pos)
    assert {tuple(sorted(f)) for f in back.tolist()} == {(0, 1, 2), (0, 2, 3)}


def test_flip_edge_refusals():
    with pytest.raises(InputError, match="boundary"):
        tri.flip_edge(square_faces(), 0, 1, SQUARE)
    with pytest.raises(InputError, match="no triangle has edge"):
        tri.flip_edge(np.array([[0, 1, 2]]), 0, 3, SQUARE)
    # a dart: 3 is pulled inside so the quad 0, 1, 2, 3 is not convex at 3
    dart = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [7.0, 3.0]])
    faces = np.array([[0, 1, 3], [1, 2, 3]])
    with pytest.raises(InputError, match="not convex"):
        tri.flip_edge(faces, 1, 3, dart)


def test_delete_point_drops_its_track_and_triangles_and_renumbers():
    pts = np.vstack([SQUARE, [[5.0, 5.0]]])  # a centre point: four triangles round it
    tracks = still(pts, shift=1.0)
    faces = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 1, 2]])
    kept, new = tri.delete_point(tracks, faces, 1)
    assert kept.points == 4
    np.testing.assert_array_equal(kept.x, tracks.x[:, [0, 2, 3, 4]])
    # faces without 1, and 2, 3, 4 renumbered to 1, 2, 3
    assert new.tolist() == [[1, 2, 3], [2, 0, 3]]
    with pytest.raises(InputError, match="not a point index"):
        tri.delete_point(tracks, faces, 5)


def test_picking_edges_and_triangles():
    faces = square_faces()
    assert tri.nearest_edge(faces, SQUARE, 5.2, 4.6) == (0, 2)
    assert tri.nearest_edge(faces, SQUARE, 5.0, -1.0) == (0, 1)
    assert tri.triangle_at(faces, SQUARE, 8.0, 2.0) == 0
    assert tri.triangle_at(faces, SQUARE, 2.0, 8.0) == 1
    assert tri.triangle_at(faces, SQUARE, 12.0, 2.0) is None


def test_face_file_round_trip_and_validation(tmp_path):
    path = tri.write_faces(tmp_path / "f.json", square_faces(), 4)
    np.testing.assert_array_equal(tri.read_faces(path, 4), square_faces())
    with pytest.raises(InputError, match="says 4 but the tracks have 5"):
        tri.read_faces(path, 5)
    path.write_text('{"faces": [[0, 1, 7]]}')
    with pytest.raises(InputError, match=r"outside 0\.\.3"):
        tri.read_faces(path, 4)
    path.write_text('{"faces": [[0, 1]]}')
    with pytest.raises(InputError, match=r"faces: expected a list of N × 3 numbers, got a list of 2 at \[0\]"):
        tri.read_faces(path, 4)
    path.write_text('{"faces": [[0, 1, "2"]], "points": 4}')
    with pytest.raises(InputError, match=r"got '2' at \[0\]\[2\]"):
        tri.read_faces(path, 4)
    path.write_text('{"faces": [[0, 1, 2.5]]}')
    with pytest.raises(InputError, match="whole numbers"):
        tri.read_faces(path, 4)
    path.write_text('{"faces": [[0, 1, 1]]}')
    with pytest.raises(InputError, match="same point twice"):
        tri.read_faces(path, 4)
