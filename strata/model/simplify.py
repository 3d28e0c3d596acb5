"""Mesh decimation to a target face count with quadric error metrics (Garland & Heckbert 1997).

Delegates to fast-simplification (Fast-Quadric-Mesh-Simplification), the well-kept decimator the brief
names: 200k → 2k triangles in a fraction of a second. That decimator does not check the link condition,
so now and then it folds a thin flap shut: two faces on the same three vertices, back to back, which make
their edges non-manifold. Such pairs enclose nothing and are removed, which leaves a closed input closed.
"""

from __future__ import annotations

import fast_simplification
import numpy as np


def drop_folded_pairs(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove faces that share their vertex set with another face, then vertices no face uses."""
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    faces = faces[counts[inverse.ravel()] == 1]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    return vertices[used], (np.cumsum(used) - 1)[faces]


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``faces`` to about ``target_faces`` triangles; meshes already that small come back unchanged."""
    if target_faces <= 0:
        raise ValueError("target_faces must be positive")
    if len(faces) <= target_faces:
        return vertices, faces
    reduction = 1.0 - target_faces / len(faces)
    v, f = fast_simplification.simplify(vertices.astype(np.float64), faces.astype(np.int64),
                                        target_reduction=reduction)
    return drop_folded_pairs(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64))
