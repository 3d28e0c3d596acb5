"""Mesh decimation by quadric-error edge collapse that keeps a closed manifold closed and manifold.

Garland & Heckbert (1997): each vertex carries the quadric Q = Σ area·[n; d][n; d]ᵀ of the planes
n·x + d = 0 of its faces; collapsing edge (u, v) to the point p that minimizes p̃ᵀ(Q_u + Q_v)p̃ costs that
error, and the cheapest collapses go first. Collapses run in passes, as in Fast-Quadric-Mesh-Simplification:
each pass takes the edges below a cost threshold (the k-th smallest cost, k the collapses still needed,
widened when the manifold checks below block most of them) in order of cost and collapses those whose
neighbourhood no earlier collapse of the pass has touched.

Unlike fast-simplification (which left a dozen non-manifold edges in an 8k-face hull; measurements in
docs/architecture.md), a collapse happens only when it keeps the surface a 2-manifold:

- the link condition: u and v have exactly two common neighbours a, b, the far corners of their two faces;
- u and v are not two corners of a tetrahedron's worth of faces ((u, a, b) and (v, a, b) both exist), whose
  collapse would fold two faces back to back;
- no face around u or v flips (its normal turns by more than ~80°) or degenerates.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# A face may turn by at most this much (cosine) in one collapse.
MIN_NORMAL_COSINE = 0.2


@njit(cache=True)
def _face_quadrics(V, F, Q):
    for f in range(len(F)):
        a, b, c = V[F[f, 0]], V[F[f, 1]], V[F[f, 2]]
        n = np.cross(b - a, c - a)
        double_area = np.sqrt(n @ n)
        if double_area == 0.0:
            continue
        n = n / double_area
        d = -(n @ a)
        p = np.array([n[0], n[1], n[2], d])
        w = 0.5 * double_area
        q = np.empty(10)
        k = 0
        for i in range(4):
            for j in range(i, 4):
                q[k] = w * p[i] * p[j]
                k += 1
        for v in range(3):
            Q[F[f, v]] += q


@njit(cache=True)
def _error(q, p):
    x, y, z = p[0], p[1], p[2]
    return (q[0] * x * x + 2 * q[1] * x * y + 2 * q[2] * x * z + 2 * q[3] * x + q[4] * y * y + 2 * q[5] * y * z
            + 2 * q[6] * y + q[7] * z * z + 2 * q[8] * z + q[9])


@njit(cache=True)
def _best_point(q, a, b):
    """The point minimizing the quadric (if well conditioned and within one edge length of the edge's
    midpoint), else the best of a, b and their midpoint.

    Solves A p = −g for the quadric's A = [[q0 q1 q2] [q1 q4 q5] [q2 q5 q7]], g = (q3, q6, q8) by Cramer's
    rule (no allocation: this runs for every edge in every pass).
    """
    a00, a01, a02, a11, a12, a22 = q[0], q[1], q[2], q[4], q[5], q[7]
    g0, g1, g2 = -q[3], -q[6], -q[8]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    scale = max(abs(a00), abs(a11), abs(a22)) + 1e-300
    if abs(det) > 1e-10 * scale**3:
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        p = np.empty(3)
        p[0] = (c00 * g0 + c01 * g1 + c02 * g2) / det
        p[1] = (c01 * g0 + c11 * g1 + c12 * g2) / det
        p[2] = (c02 * g0 + c12 * g1 + c22 * g2) / det
        # A nearly singular quadric can put its minimum far off the edge: a spike. Keep p near the edge.
        m = 0.5 * (a + b)
        d = p - m
        e = b - a
        if d @ d <= e @ e:
            return p, _error(q, p)
    best, best_err = a, _error(q, a)
    for cand in (b, 0.5 * (a + b)):
        e = _error(q, cand)
        if e < best_err:
            best, best_err = cand, e
    return best.copy(), best_err


@njit(cache=True)
def _incidence(F, alive, nv):
    """Linked lists of each vertex's corners (3f + k) over the living faces."""
    head = np.full(nv, -1, dtype=np.int64)
    nxt = np.full(3 * len(F), -1, dtype=np.int64)
    for f in range(len(F)):
        if alive[f]:
            for k in range(3):
                node = 3 * f + k
                v = F[f, k]
                nxt[node] = head[v]
                head[v] = node
    return head, nxt


@njit(cache=True)
def _normal(a, b, c):
    n = np.cross(b - a, c - a)
    return n, np.sqrt(n @ n)


@njit(cache=True)
def _keeps_faces(V, F, head, nxt, moving, other, p):
    """Whether moving vertex ``moving`` to p flips or degenerates none of its faces that lack ``other``."""
    node = head[moving]
    while node >= 0:
        f = node // 3
        if F[f, 0] != other and F[f, 1] != other and F[f, 2] != other:
            k = node % 3
            a, b, c = V[F[f, 0]], V[F[f, 1]], V[F[f, 2]]
            n0, l0 = _normal(a, b, c)
            pa = p if k == 0 else a
            pb = p if k == 1 else b
            pc = p if k == 2 else c
            n1, l1 = _normal(pa, pb, pc)
            if l1 <= 1e-12 * l0 or n0 @ n1 < MIN_NORMAL_COSINE * l0 * l1:
                return False
        node = nxt[node]
    return True


@njit(cache=True, parallel=True)
def _edge_costs(V, F, alive, Q):
    cost = np.full(3 * len(F), np.inf)
    for f in prange(len(F)):
        if alive[f]:
            for k in range(3):
                u, v = F[f, k], F[f, (k + 1) % 3]
                if u < v:
                    cost[3 * f + k] = _best_point(Q[u] + Q[v], V[u], V[v])[1]
    return cost


@njit(cache=True)
def _has_face(F, head, nxt, a, b, c):
    """Whether a living face of vertex a also has vertices b and c."""
    node = head[a]
    while node >= 0:
        f = node // 3
        hb = F[f, 0] == b or F[f, 1] == b or F[f, 2] == b
        hc = F[f, 0] == c or F[f, 1] == c or F[f, 2] == c
        if hb and hc:
            return True
        node = nxt[node]
    return False


@njit(cache=True)
def _collapse_pass(V, F, alive, Q, alive_count, target, stamp, tick, widen):
    nv = len(V)
    head, nxt = _incidence(F, alive, nv)
    # Candidate edges: each edge once, from the face that traverses it with its smaller vertex first; slot
    # 3f + k holds face f's edge k (cost ∞ where that is not a candidate).
    cost = _edge_costs(V, F, alive, Q)
    n_edges = len(cost)
    needed = (alive_count - target + 1) // 2
    if n_edges == 0 or needed <= 0:
        return alive_count, tick
    k = min(n_edges - 1, needed * widen)
    threshold = np.partition(cost, k)[k]
    picked = np.flatnonzero((cost <= threshold) & (cost < np.inf))
    order = picked[np.argsort(cost[picked])]
    dirty = np.zeros(nv, dtype=np.bool_)
    far = np.empty(2, dtype=np.int64)
    for e in order:
        if alive_count <= target:
            break
        u, v = F[e // 3, e % 3], F[e // 3, (e % 3 + 1) % 3]
        if dirty[u] or dirty[v]:
            continue
        # Faces on edge (u, v) and the far corners; mark u's neighbours.
        tick += 1
        node = head[u]
        while node >= 0:
            f = node // 3
            for j in range(3):
                stamp[F[f, j]] = tick
            node = nxt[node]
        shared = 0
        common = 0
        node = head[v]
        while node >= 0:
            f = node // 3
            has_u = F[f, 0] == u or F[f, 1] == u or F[f, 2] == u
            if has_u:
                if shared < 2:
                    for j in range(3):
                        if F[f, j] != u and F[f, j] != v:
                            far[shared] = F[f, j]
                shared += 1
            node = nxt[node]
        if shared != 2:
            continue
        # Link condition: count v's neighbours (other than u) that are also u's neighbours.
        tick += 1
        node = head[v]
        while node >= 0:
            f = node // 3
            for j in range(3):
                w = F[f, j]
                if w != u and w != v and stamp[w] == tick - 1:
                    stamp[w] = tick  # count each common neighbour once
                    common += 1
            node = nxt[node]
        if common != 2:
            continue
        # Not the last two faces' worth of a tetrahedron: faces (u, a, b) and (v, a, b) on the far corners.
        if _has_face(F, head, nxt, u, far[0], far[1]) and _has_face(F, head, nxt, v, far[0], far[1]):
            continue
        q = Q[u] + Q[v]
        p, _ = _best_point(q, V[u], V[v])
        if not (_keeps_faces(V, F, head, nxt, u, v, p) and _keeps_faces(V, F, head, nxt, v, u, p)):
            continue
        # Collapse v into u: kill the two shared faces, relabel v's other corners, splice the lists.
        node = head[v]
        tail = -1
        while node >= 0:
            f = node // 3
            if F[f, 0] == u or F[f, 1] == u or F[f, 2] == u:
                if alive[f]:
                    alive[f] = False
                    alive_count -= 1
            else:
                F[f, node % 3] = u
            tail = node
            node = nxt[node]
        if tail >= 0:
            nxt[tail] = head[u]
            head[u] = head[v]
        head[v] = -1
        V[u] = p
        Q[u] = q
        node = head[u]
        while node >= 0:
            f = node // 3
            for j in range(3):
                dirty[F[f, j]] = True
            node = nxt[node]
    return alive_count, tick


@njit(cache=True)
def _decimate(V, F, target, max_passes):
    Q = np.zeros((len(V), 10))
    _face_quadrics(V, F, Q)
    alive = np.ones(len(F), dtype=np.bool_)
    alive_count = len(F)
    stamp = np.zeros(len(V), dtype=np.int64)
    tick = 0
    widen = 1  # grows when the cheapest edges are mostly blocked by the manifold checks
    for _ in range(max_passes):
        before = alive_count
        alive_count, tick = _collapse_pass(V, F, alive, Q, alive_count, target, stamp, tick, widen)
        if alive_count <= target:
            break
        if before - alive_count < (before - target) // 16:
            if widen >= 2 * len(F):
                break
            widen *= 4
    return alive


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int,
             max_passes: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``faces`` to about ``target_faces`` triangles (fewer only where no valid collapse is left)."""
    if target_faces <= 0:
        raise ValueError("target_faces must be positive")
    if len(faces) <= target_faces:
        return vertices, faces
    V = np.array(vertices, dtype=np.float64)
    F = np.array(faces, dtype=np.int64)
    alive = _decimate(V, F, target_faces, max_passes)
    F = F[alive]
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    return V[used], (np.cumsum(used) - 1)[F]
