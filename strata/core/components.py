"""Connected pieces of a triangle mesh: union-find over the vertices its faces share (with path halving), each
vertex labelled by its piece's root, the piece's smallest vertex index."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def vertex_roots(faces: np.ndarray, count: int) -> np.ndarray:
    """Per vertex of ``count``, the root vertex of the connected piece its faces ``faces`` (m, 3) join it to (a
    vertex no face uses is its own piece)."""
    parent = np.arange(count)
    for f in range(len(faces)):
        for j in (1, 2):
            a, b = faces[f, 0], faces[f, j]
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:
                parent[max(a, b)] = min(a, b)
    for v in range(count):
        root = v
        while parent[root] != root:
            root = parent[root]
        parent[v] = root
    return parent
