"""A triangulation of the tracked points, and the edits a person makes to it (thesis §6.1.1, Fig 6.2).

Orthographic structure from motion gives a 3-D point per track but no surface. As in the thesis, the surface
is a Delaunay triangulation of the points' image positions — here each point's *mean* position over the
frames where it is tracked, so one triangulation serves the whole sequence — which a person then inspects
and corrects in the track editor (:mod:`strata.apps.track_editor`): deleting bad triangles and tracks,
adding triangles and flipping edges where the image-space triangulation cuts across a depth discontinuity.

Faces are an (F, 3) int64 array of point indices, each triangle oriented so its signed area in pixel
coordinates (x right, y down) is positive. Every edit is a pure function returning a new array; a bad edit
raises :class:`~strata.core.errors.InputError` naming what is wrong, so the editor can show the message and keep
the faces it had. The face file is JSON ``{"points": N, "faces": [[a, b, c], …]}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from strata.capture.tracks import Tracks
from strata.core import fields
from strata.core.errors import InputError
from strata.core.jsonio import read_json
from strata.core.outputs import atomic_path

#: Boundary triangles whose smallest angle is under this (degrees) are peeled off by :func:`delaunay`.
MIN_BOUNDARY_ANGLE = 5.0
#: A triangle is degenerate when twice its area is at most this fraction of its longest edge squared
#: (its height is under 1e-9 of that edge): :func:`add_triangle` refuses it and :func:`delaunay` drops it.
DEGENERATE = 1e-9


def mean_positions(tracks: Tracks) -> np.ndarray:
    """(N, 2): each point's mean (x, y) over the frames where it is tracked; NaN for a point never seen."""
    vis = tracks.visible
    count = vis.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.where(vis, tracks.x, 0.0).sum(axis=0) / count
        y = np.where(vis, tracks.y, 0.0).sum(axis=0) / count
    return np.stack([x, y], axis=1)


def signed_area2(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Twice the signed area of each face in pixel coordinates (positive: the orientation faces keep)."""
    p = np.asarray(positions, np.float64)
    a, b, c = (p[faces[:, i]] for i in range(3))
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _longest_edge2(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, np.float64)
    a, b, c = (p[faces[:, i]] for i in range(3))
    return np.max([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1), ((a - c) ** 2).sum(1)], axis=0)


def min_angles(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each face's smallest interior angle, in degrees."""
    p = np.asarray(positions, np.float64)
    corners = [p[faces[:, i]] for i in range(3)]
    angles = []
    for i in range(3):
        o, u, v = corners[i], corners[(i + 1) % 3], corners[(i + 2) % 3]
        e1, e2 = u - o, v - o
        cos = (e1 * e2).sum(1) / np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.min(angles, axis=0)


def _oriented(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    faces = np.array(faces, np.int64).reshape(-1, 3)
    flip = signed_area2(positions, faces) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def _edge_use(faces: np.ndarray) -> dict[tuple[int, int], list[int]]:
    use: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(faces.tolist()):
        for i in range(3):
            a, b = tri[i], tri[(i + 1) % 3]
            use.setdefault((min(a, b), max(a, b)), []).append(f)
    return use


def boundary_faces(faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the face has an edge no other face shares."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    out = np.zeros(len(faces), bool)
    for users in _edge_use(faces).values():
        if len(users) == 1:
            out[users[0]] = True
    return out


def delaunay(tracks: Tracks, min_boundary_angle: float = MIN_BOUNDARY_ANGLE) -> np.ndarray:
    """Delaunay triangulation of the points' mean positions (:func:`mean_positions`), as (F, 3) faces.

    Slivers are dropped by this rule: degenerate triangles (height under :data:`DEGENERATE` of the longest
    edge) go wherever they are, and then boundary triangles whose smallest angle is under
    ``min_boundary_angle`` degrees are peeled off repeatedly until every boundary triangle is fatter. Only the
    boundary is peeled because there the slivers are artefacts of the convex hull closing over a concave
    outline; inside, Delaunay already maximises the smallest angle, so a thin triangle there is the best any
    triangulation of those points has and removing it would only punch a hole. Points never tracked and
    points that coincide with another are left out of every face.
    """
    from scipy.spatial import Delaunay, QhullError

    pos = mean_positions(tracks)
    live = np.flatnonzero(np.isfinite(pos).all(axis=1))
    if len(live) < 3:
        raise InputError("tracks", "points", f"need at least 3 tracked points to triangulate, got {len(live)}")
    try:
        tri = Delaunay(pos[live])
    except QhullError:
        raise InputError("tracks", "points", "the points' mean positions are collinear: nothing to triangulate") \
            from None
    faces = _oriented(pos, live[tri.simplices])
    faces = faces[signed_area2(pos, faces) > DEGENERATE * _longest_edge2(pos, faces)]
    while len(faces):
        peel = boundary_faces(faces) & (min_angles(pos, faces) < min_boundary_angle)
        if not peel.any():
            break
        faces = faces[~peel]
    return faces


def validate_faces(faces: np.ndarray, points: int, source: object = "faces") -> np.ndarray:
    """The faces as (F, 3) int64, or :class:`InputError`: wrong shape, an index outside 0..points-1, or a face
    naming one point twice."""
    arr = np.asarray(faces)
    if arr.size == 0:
        return np.zeros((0, 3), np.int64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(source, "faces", f"expected F×3 point indices, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise InputError(source, "faces", "point indices must be whole numbers")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= points)
    if bad.any():
        f, i = np.argwhere(bad)[0]
        raise InputError(source, f"faces[{f}]", f"point {arr[f, i]} is outside 0..{points - 1}")
    repeat = (arr[:, 0] == arr[:, 1]) | (arr[:, 1] == arr[:, 2]) | (arr[:, 0] == arr[:, 2])
    if repeat.any():
        raise InputError(source, f"faces[{int(np.argmax(repeat))}]", "names the same point twice")
    return arr


def _check_point(p: int, points: int, what: str = "point") -> int:
    if not isinstance(p, int | np.integer) or not 0 <= p < points:
        raise InputError("edit", what, f"{p} is not a point index 0..{points - 1}")
    return int(p)


def delete_triangle(faces: np.ndarray, f: int) -> np.ndarray:
    """The faces without face ``f``."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    if not isinstance(f, int | np.integer) or not 0 <= f < len(faces):
        raise InputError("edit", "triangle", f"{f} is not a triangle index 0..{len(faces) - 1}"
                         if len(faces) else "there are no triangles to delete")
    return np.delete(faces, int(f), axis=0)


def add_triangle(faces: np.ndarray, a: int, b: int, c: int, positions: np.ndarray) -> np.ndarray:
    """The faces with triangle a, b, c appended (oriented positive at ``positions``). Refused: an index out of
    range, a repeated point, a point without a position, a triangle already there, a zero-area one, or one
    giving an edge a third triangle."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    positions = np.asarray(positions, np.float64)
    idx = [_check_point(p, len(positions)) for p in (a, b, c)]
    if len(set(idx)) < 3:
        raise InputError("edit", "triangle", f"needs three different points, got {idx}")
    if not np.isfinite(positions[idx]).all():
        raise InputError("edit", "triangle", f"a point of {idx} has no position")
    if len(faces) and (np.sort(faces, axis=1) == np.sort(idx)).all(axis=1).any():
        raise InputError("edit", "triangle", f"{idx} is already a triangle")
    new = np.array([idx], np.int64)
    if abs(signed_area2(positions, new)[0]) <= DEGENERATE * _longest_edge2(positions, new)[0]:
        raise InputError("edit", "triangle", f"{idx} has zero area (the points are collinear)")
    use = _edge_use(faces)
    for i in range(3):
        u, v = idx[i], idx[(i + 1) % 3]
        if len(use.get((min(u, v), max(u, v)), ())) >= 2:
            raise InputError("edit", "triangle", f"edge {u}–{v} already borders two triangles")
    return np.vstack([faces, _oriented(positions, new)])


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
    return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))


def flip_edge(faces: np.ndarray, a: int, b: int, positions: np.ndarray) -> np.ndarray:
    """The faces with edge a–b flipped: the two triangles a, b, c and b, a, d become c, d, a and d, c, b, in
    their places. Refused when no triangle has the edge, only one does (a boundary edge), more than two do, the
    quadrilateral a, c, b, d is not strictly convex (the new diagonal would fold a triangle over), or c–d is
    already an edge."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    positions = np.asarray(positions, np.float64)
    a, b = _check_point(a, len(positions)), _check_point(b, len(positions))
    users = _edge_use(faces).get((min(a, b), max(a, b)), [])
    if not users:
        raise InputError("edit", "edge", f"no triangle has edge {a}–{b}")
    if len(users) == 1:
        raise InputError("edit", "edge", f"edge {a}–{b} is on the boundary (one triangle): nothing to flip to")
    if len(users) > 2:
        raise InputError("edit", "edge", f"edge {a}–{b} borders {len(users)} triangles")
    f1, f2 = users
    c = int(next(v for v in faces[f1] if v not in (a, b)))
    d = int(next(v for v in faces[f2] if v not in (a, b)))
    if c == d:
        raise InputError("edit", "edge", f"triangles {f1} and {f2} are the same triangle twice")
    pa, pb, pc, pd = positions[[a, b, c, d]]
    if not np.isfinite([pa, pb, pc, pd]).all():
        raise InputError("edit", "edge", "a point of the quadrilateral has no position")
    convex = _orient(pa, pb, pc) * _orient(pa, pb, pd) < 0 and _orient(pc, pd, pa) * _orient(pc, pd, pb) < 0
    if not convex:
        raise InputError("edit", "edge", f"the quadrilateral {a}, {c}, {b}, {d} around edge {a}–{b} is not convex")
    if (min(c, d), max(c, d)) in _edge_use(faces):
        raise InputError("edit", "edge", f"the other diagonal {c}–{d} is already an edge")
    out = faces.copy()
    out[[f1, f2]] = _oriented(positions, np.array([[c, d, a], [d, c, b]]))
    return out


def delete_point(tracks: Tracks, faces: np.ndarray, p: int) -> tuple[Tracks, np.ndarray]:
    """The tracks without track ``p`` and the faces without every triangle using it, the points after ``p``
    renumbered down by one."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    p = _check_point(p, tracks.points)
    keep = np.delete(np.arange(tracks.points), p)
    kept = faces[~(faces == p).any(axis=1)]
    return tracks.subset(keep), np.where(kept > p, kept - 1, kept)


def nearest_edge(faces: np.ndarray, positions: np.ndarray, x: float, y: float) -> tuple[int, int] | None:
    """The edge (a, b), a < b, of any face nearest to the point (x, y) in ``positions``; None without faces."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    positions = np.asarray(positions, np.float64)
    edges = np.array(sorted(_edge_use(faces)), np.int64).reshape(-1, 2)
    if not len(edges):
        return None
    p, q = positions[edges[:, 0]], positions[edges[:, 1]]
    d = q - p
    t = np.clip(((np.array([x, y]) - p) * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(p + t[:, None] * d - [x, y], axis=1)
    dist[~np.isfinite(dist)] = np.inf
    if not np.isfinite(dist).any():
        return None
    a, b = edges[int(np.argmin(dist))]
    return int(a), int(b)


def triangle_at(faces: np.ndarray, positions: np.ndarray, x: float, y: float) -> int | None:
    """The index of a face containing (x, y) at ``positions`` (the first, if they overlap), or None."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    if not len(faces):
        return None
    pos = np.asarray(positions, np.float64)
    q = np.array([x, y], np.float64)
    a, b, c = (pos[faces[:, i]] for i in range(3))

    def side(u, v):
        return (v[:, 0] - u[:, 0]) * (q[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (q[0] - u[:, 0])

    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
    inside &= np.isfinite(s1 + s2 + s3) & (np.abs(signed_area2(pos, faces)) > 0)
    hits = np.flatnonzero(inside)
    return int(hits[0]) if len(hits) else None


def read_faces(path: str | os.PathLike, points: int) -> np.ndarray:
    """Read and validate a face file against ``points`` tracks."""
    path = Path(path)
    doc = fields.json_object(read_json(path), path, "faces")
    if "points" in doc and fields.integer(doc["points"], path, "points") != points:
        raise InputError(path, "points", f"says {doc['points']} but the tracks have {points}")
    return validate_faces(fields.numbers(doc.get("faces", fields.MISSING), path, "faces", (None, 3)), points, path)


def write_faces(path: str | os.PathLike, faces: np.ndarray, points: int) -> Path:
    """Write a face file atomically."""
    path = Path(path)
    faces = validate_faces(faces, points)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"points": int(points), "faces": faces.tolist()}))
    return path
