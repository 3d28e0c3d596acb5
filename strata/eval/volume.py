"""Volume overlap of two closed meshes, measured exactly along vertical columns.

On an R×R grid of columns (x_i, y_j) over the union of the meshes' boxes, each mesh's crossings with the
column's vertical line are found by a point-in-triangle test in xy and its z by barycentric interpolation;
sorted, they pair into inside intervals (parity: each entry is followed by an exit). The lengths of the
intersection and of the union of the two meshes' intervals, summed over columns, give
IoU = |A ∩ B| / |A ∪ B| with exact 1D lengths and only the xy plane sampled.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _column_crossings(V, F, x0, y0, hx, hy, R, offsets, out, write):
    """Count (write=False) or store (write=True) every triangle's z at the columns it covers."""
    counts = np.zeros(R * R, dtype=np.int64)
    for f in range(len(F)):
        a, b, c = V[F[f, 0]], V[F[f, 1]], V[F[f, 2]]
        det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        if det == 0.0:
            continue
        i0 = max(int(np.ceil((min(a[0], b[0], c[0]) - x0) / hx)), 0)
        i1 = min(int(np.floor((max(a[0], b[0], c[0]) - x0) / hx)), R - 1)
        j0 = max(int(np.ceil((min(a[1], b[1], c[1]) - y0) / hy)), 0)
        j1 = min(int(np.floor((max(a[1], b[1], c[1]) - y0) / hy)), R - 1)
        for i in range(i0, i1 + 1):
            x = x0 + i * hx
            for j in range(j0, j1 + 1):
                y = y0 + j * hy
                wb = ((x - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (y - a[1])) / det
                wc = ((b[0] - a[0]) * (y - a[1]) - (x - a[0]) * (b[1] - a[1])) / det
                if wb < 0.0 or wc < 0.0 or wb + wc > 1.0:
                    continue
                col = i * R + j
                if write:
                    out[offsets[col] + counts[col]] = a[2] + wb * (b[2] - a[2]) + wc * (c[2] - a[2])
                counts[col] += 1
    return counts


def _crossings(vertices, faces, x0, y0, hx, hy, R):
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    dummy = np.zeros(1)
    counts = _column_crossings(V, F, x0, y0, hx, hy, R, np.zeros(1, dtype=np.int64), dummy, False)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    z = np.empty(offsets[-1])
    _column_crossings(V, F, x0, y0, hx, hy, R, offsets, z, True)
    return offsets, z


@njit(cache=True)
def _overlap(oa, za, ob, zb, R):
    inter = 0.0
    union = 0.0
    for col in range(R * R):
        a = np.sort(za[oa[col]:oa[col + 1]])
        b = np.sort(zb[ob[col]:ob[col + 1]])
        na, nb = len(a) // 2 * 2, len(b) // 2 * 2  # an odd count (a grazing hit) drops its last crossing
        events = np.concatenate((a[:na], b[:nb]))
        kinds = np.concatenate((np.zeros(na, dtype=np.int64), np.ones(nb, dtype=np.int64)))
        order = np.argsort(events)
        inside = np.zeros(2, dtype=np.int64)
        prev = 0.0
        for e in order:
            z = events[e]
            if inside[0] and inside[1]:
                inter += z - prev
            if inside[0] or inside[1]:
                union += z - prev
            inside[kinds[e]] ^= 1
            prev = z
    return inter, union


def volume_iou(vertices_a: np.ndarray, faces_a: np.ndarray, vertices_b: np.ndarray, faces_b: np.ndarray,
               resolution: int = 256) -> float:
    """IoU of the volumes enclosed by two closed triangle meshes (1.0 when identical)."""
    lo = np.minimum(vertices_a.min(axis=0), vertices_b.min(axis=0))
    hi = np.maximum(vertices_a.max(axis=0), vertices_b.max(axis=0))
    # Column positions offset by an irrational fraction so they rarely pass exactly through mesh edges.
    h = (hi[:2] - lo[:2]) / resolution
    x0, y0 = lo[:2] + h * np.array([0.5 / np.sqrt(2), 0.5 / np.sqrt(3)])
    oa, za = _crossings(vertices_a, faces_a, x0, y0, h[0], h[1], resolution)
    ob, zb = _crossings(vertices_b, faces_b, x0, y0, h[0], h[1], resolution)
    inter, union = _overlap(oa, za, ob, zb, resolution)
    return 1.0 if union == 0 else inter / union
