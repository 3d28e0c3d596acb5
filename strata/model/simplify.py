"""Mesh decimation to a target face count with quadric error metrics (Garland & Heckbert 1997).

Delegates to fast-simplification (Fast-Quadric-Mesh-Simplification), the well-kept decimator the brief
names: 200k → 2k triangles in a fraction of a second.
"""

from __future__ import annotations

import fast_simplification
import numpy as np


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``faces`` to about ``target_faces`` triangles; meshes already that small come back unchanged."""
    if target_faces <= 0:
        raise ValueError("target_faces must be positive")
    if len(faces) <= target_faces:
        return vertices, faces
    reduction = 1.0 - target_faces / len(faces)
    v, f = fast_simplification.simplify(vertices.astype(np.float64), faces.astype(np.int64),
                                        target_reduction=reduction)
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
