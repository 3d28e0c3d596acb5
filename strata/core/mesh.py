"""Triangle meshes with texture coordinates: the macro-scale geometry every model and scene object carries.

Vertex normals are the area-weighted average of the incident faces' normals (the cross product of two edges
is twice the face's area times its unit normal, so summing unnormalized cross products weights by area).
Texture coordinates follow glTF: (0, 0) is the texture's top-left corner, v grows downward.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from strata.core.errors import InputError


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """``positions`` (n, 3) float32, ``faces`` (m, 3) int32, optional ``uvs`` (n, 2) and ``normals`` (n, 3)."""

    positions: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    normals: np.ndarray | None = None

    def validated(self, source: object = "mesh") -> TriangleMesh:
        """The mesh with arrays cast to their dtypes, or :class:`InputError` naming the bad field."""
        pos = np.asarray(self.positions, dtype=np.float32)
        faces = np.asarray(self.faces)
        if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
            raise InputError(source, "positions", f"expected (n, 3) vertex positions, got shape {pos.shape}")
        if not np.isfinite(pos).all():
            raise InputError(source, "positions", "holds non-finite values")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or not np.issubdtype(faces.dtype, np.integer):
            raise InputError(source, "faces", f"expected (m, 3) integer vertex indices, got shape {faces.shape}")
        bad = (faces < 0) | (faces >= len(pos))
        if bad.any():
            f, k = np.argwhere(bad)[0]
            raise InputError(source, f"faces[{f}]", f"vertex index {faces[f, k]} is outside 0..{len(pos) - 1}")
        extra = {}
        for name, width in (("uvs", 2), ("normals", 3)):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=np.float32)
            if a.shape != (len(pos), width):
                raise InputError(source, name, f"expected ({len(pos)}, {width}), got shape {a.shape}")
            if not np.isfinite(a).all():
                raise InputError(source, name, "holds non-finite values")
            extra[name] = a
        return TriangleMesh(pos, faces.astype(np.int32), extra.get("uvs"), extra.get("normals"))

    def vertex_normals(self) -> np.ndarray:
        """The stored normals, or area-weighted face normals averaged at each vertex (n, 3) float32."""
        if self.normals is not None:
            return self.normals
        p = self.positions.astype(np.float64)
        a, b, c = (p[self.faces[:, i]] for i in range(3))
        face_n = np.cross(b - a, c - a)
        n = np.zeros_like(p)
        for i in range(3):
            np.add.at(n, self.faces[:, i], face_n)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return (n / np.where(length > 0, length, 1.0)).astype(np.float32)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.positions.min(axis=0), self.positions.max(axis=0)


def join_pieces(pieces: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], fresh: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of reduced pieces that share vertices by id, as decimated slabs share their locked borders.

    Each piece is (ids, origin, positions, faces), as a border-keeping reducer leaves it: ``ids`` of the piece's
    vertices before reduction, and per vertex after it, ``origin``, its index among those, or −1 for a vertex of
    its own (such as a copy a handle cut made), which gets an id of its own counted from ``fresh``; faces index
    the reduced vertices. Vertices come out in the order of their ids.
    """
    ids, positions, faces, offset = [], [], [], 0
    for before, origin, v, f in pieces:
        key = before[np.maximum(origin, 0)]
        new = origin < 0
        count = int(np.count_nonzero(new))
        key[new] = fresh + np.arange(count)
        fresh += count
        ids.append(key)
        positions.append(v)
        faces.append(f + offset)
        offset += len(key)
    keys, joined = np.unique(np.concatenate(ids), return_inverse=True)
    vertices = np.empty((len(keys), 3))
    vertices[joined] = np.concatenate(positions)
    return vertices, joined[np.concatenate(faces)]


def quad(width: float, height: float) -> TriangleMesh:
    """A width × height rectangle centred at the origin in the plane z = 0, facing +z, with UV (0, 0) at its
    top-left (−x, +y) corner: the image plane of a fixed-camera model."""
    hw, hh = width / 2, height / 2
    positions = np.array([[-hw, hh, 0], [hw, hh, 0], [hw, -hh, 0], [-hw, -hh, 0]], dtype=np.float32)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
    faces = np.array([[0, 3, 2], [0, 2, 1]], dtype=np.int32)  # counter-clockwise seen from +z
    return TriangleMesh(positions, faces, uvs, np.tile(np.float32([0, 0, 1]), (4, 1)))


def uv_sphere(radius: float = 1.0, rings: int = 16, segments: int = 32) -> TriangleMesh:
    """A latitude–longitude sphere: u = longitude / 2π (a seam column of duplicated vertices at u = 1),
    v = colatitude / π (v = 0 at the north pole +z)."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    normals = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    uvs = np.stack([p / (2 * np.pi), t / np.pi], axis=-1).reshape(-1, 2)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    # a and d meet at the north pole, b and c at the south pole: the pole rows get one triangle per quad
    faces = np.concatenate([np.stack([a, b, c], -1)[:-1].reshape(-1, 3), np.stack([a, c, d], -1)[1:].reshape(-1, 3)])
    return TriangleMesh((radius * normals).astype(np.float32), faces.astype(np.int32), uvs.astype(np.float32),
                        normals.astype(np.float32))
