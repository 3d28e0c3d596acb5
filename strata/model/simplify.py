"""Mesh decimation by quadric-error edge collapse that keeps a closed manifold closed and manifold.

Garland & Heckbert (1997): each vertex carries the quadric Q = Σ area·[n; d][n; d]ᵀ of the planes
n·x + d = 0 of its faces; collapsing edge (u, v) to the point p that minimizes p̃ᵀ(Q_u + Q_v)p̃ costs that
error, and the cheapest collapses go first.

Collapses run in rounds instead of through one global priority queue, as in the parallel and
multiple-choice decimations (Wu & Kobbelt 2002, "Fast mesh decimation by multiple-choice techniques";
Fast-Quadric-Mesh-Simplification's threshold passes). A pass takes the edges whose cost is at most the k-th
smallest (k = ``PASS_FRACTION`` × the collapses still needed, widened when the manifold checks below block
most of them) and collapses each whose two vertices no earlier collapse of the pass has moved, so every
collapse is exact for the quadrics it sees. While the mesh has more than ``COARSE_RATIO`` × the target's
faces the pass walks its edges in memory order (errors are tiny there and the order hardly matters, while
a walk in cost order jumps all over a 4 M-face mesh and waits on memory); after that, cheapest first.
Vertices are renumbered in the order the faces first use them, so neighbours sit near in memory. Each
edge's cost is cached in the slot 3f + j of the face f that traverses it with its smaller vertex first; a
collapse recomputes only the slots of the edges at its surviving vertex, and vertex-face incidence is a
linked list per vertex that the collapses keep exact (dead faces unlinked, the removed vertex's list
relabelled and spliced), so nothing is rebuilt between passes.

Unlike fast-simplification and meshoptimizer (which leave hundreds of non-manifold edges in the lego hull;
measurements in docs/architecture.md), a collapse happens only when it keeps the surface a 2-manifold:

- the edge has exactly two faces, and the link condition holds: u and v have exactly two common
  neighbours, the far corners of those faces (Dey, Edelsbrunner, Guha & Nekhayev 1999, "Topology
  preserving edge contraction");
- u and v are not two corners of a tetrahedron's worth of faces ((u, a, b) and (v, a, b) both exist), whose
  collapse would fold two faces back to back;
- no face around u or v flips (its normal turns by more than ~80°) or degenerates.

The link condition keeps the genus, so a hull with hundreds of small handles (aliasing tunnels a cell wide:
the lego hull at N=512 has χ = −1258) cannot go below the faces those handles need, and the collapses it is
left with cost shape. Where a cheap edge fails the link condition because u, v and exactly one more common
neighbour w bound a triangle that is no face (a loop of three edges around a handle or a neck), the surface
is cut along that loop and both sides are capped with a triangle, the topological surgery of Guskov & Wood
(2001, "Topological noise removal") on the shortest loop there is: u, v and w are each split in two, the
copies taking the faces on the loop's right, so the mesh stays closed and manifold and its Euler
characteristic rises by 2 (one handle fewer, or one more component). Each copy moves a quarter of the way
toward its own side's neighbours and adds its side's face planes to its quadric, so the two sides do not
collapse onto the same points (viewers that weld vertices would join them again). A loop is cut only if its
perimeter is at most ``max_loop`` edges of the target resolution (a tube that thin cannot be kept at that
resolution anyway) and more than ``SMALL_PIECE`` vertices lie on each of its sides (the loop around a
valence-3 vertex or a speck would split off debris, not a handle; there the collapse just waits).

Specks, connected pieces smaller than ``speck`` target edges across (the one-cell floaters of a sampled hull,
1249 of the lego hull's 1276 pieces, and the pieces cuts split off and collapses shrank), are dropped before
and after: each would keep at least 4 faces of the budget and add nothing at the target resolution.

``decimate_piece`` decimates an open piece of a closed surface (a slab of a hull, made and reduced one at a
time by :func:`strata.capture.mi_surface.extract_surface`): the vertices of its border edges are locked (no
collapse touches them, no loop through them is cut), so the reduced pieces join along their borders, and a
final ``decimate`` of the joined surface does the rest. Every kernel releases the GIL (numba's
``nogil``), so that the slabs decimate on several threads at once. ``decimate(…, in_parts=True)`` does the same
with a mesh of more than ``PARTS_ABOVE`` × the target's faces: four fixed slices along the longest axis, each reduced
on a thread to ``PART_FACTOR`` × its share with its border locked, then joined and finished (unless a slice's
border is too large for its share), so its first collapses use every core and its last ones go cheapest first.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import njit

from strata.core.components import vertex_roots
from strata.core.mesh import join_pieces

# A face may turn by at most this much (cosine) in one collapse.
MIN_NORMAL_COSINE = 0.2
# Each pass takes the cheapest edges up to this fraction of the collapses still needed (before widening).
PASS_FRACTION = 1.0
# Passes go through their edges in memory order while the mesh has more than this many times the target's
# faces (cache-friendly, and at those errors the order hardly matters), cheapest first after that.
COARSE_RATIO = 8
# The same for the slabs of decimate_piece, which a final decimate follows: memory order until twice the slab's
# target (cost order after that cost no time on lego's 250k-face slabs and took the final surface's mean distance
# from 5.67 to 4.95 × 10⁻⁴ of the diagonal; docs/architecture.md, scale).
PIECE_COARSE_RATIO = 2
# decimate(in_parts=True) cuts a mesh of more than PARTS_ABOVE × the target's faces into PARTS slices, decimates
# them on threads with their borders locked to PART_FACTOR × their share of the target, joins them and goes on.
# Not where a slice's share is under BORDER_FACTOR × the border vertices (locked, they would crowd it out).
PARTS_ABOVE = 8
PARTS = 4
PART_FACTOR = 4
BORDER_FACTOR = 2
# A loop is cut only where more than this many vertices lie on either side of it.
SMALL_PIECE = 32
# Defaults of decimate, in edges of the target resolution: the longest loop cut, the largest speck dropped.
MAX_LOOP = 3.0
SPECK = 1.0


@njit(cache=True, nogil=True)
def _add_plane(V, F, f, Q, t):
    """Add face f's plane quadric (weighted by its area) to Q[t]."""
    i, j, k = F[f, 0], F[f, 1], F[f, 2]
    ax, ay, az = V[i, 0], V[i, 1], V[i, 2]
    ux, uy, uz = V[j, 0] - ax, V[j, 1] - ay, V[j, 2] - az
    wx, wy, wz = V[k, 0] - ax, V[k, 1] - ay, V[k, 2] - az
    nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    double_area = np.sqrt(nx * nx + ny * ny + nz * nz)
    if double_area == 0.0:
        return
    nx, ny, nz = nx / double_area, ny / double_area, nz / double_area
    p = (nx, ny, nz, -(nx * ax + ny * ay + nz * az))
    w = 0.5 * double_area
    m = 0
    for r in range(4):
        for s in range(r, 4):
            Q[t, m] += w * p[r] * p[s]
            m += 1


@njit(cache=True, nogil=True)
def _face_quadrics(V, F, Q):
    for f in range(len(F)):
        for c in range(3):
            _add_plane(V, F, f, Q, F[f, c])


@njit(cache=True, nogil=True)
def _summed(Q, u, v):
    return (Q[u, 0] + Q[v, 0], Q[u, 1] + Q[v, 1], Q[u, 2] + Q[v, 2], Q[u, 3] + Q[v, 3], Q[u, 4] + Q[v, 4],
            Q[u, 5] + Q[v, 5], Q[u, 6] + Q[v, 6], Q[u, 7] + Q[v, 7], Q[u, 8] + Q[v, 8], Q[u, 9] + Q[v, 9])


@njit(cache=True, nogil=True)
def _error(q, x, y, z):
    return (q[0] * x * x + 2 * q[1] * x * y + 2 * q[2] * x * z + 2 * q[3] * x + q[4] * y * y + 2 * q[5] * y * z
            + 2 * q[6] * y + q[7] * z * z + 2 * q[8] * z + q[9])


@njit(cache=True, nogil=True)
def _best_point(Q, V, u, v):
    """(x, y, z, error): the point minimizing Q_u + Q_v (if well conditioned and within one edge length of
    the edge's midpoint), else the best of u, v and their midpoint.

    Solves A p = −g for the quadric's A = [[q0 q1 q2] [q1 q4 q5] [q2 q5 q7]], g = (q3, q6, q8) by Cramer's
    rule, in scalars (no allocation: this runs for every edge a collapse touches).
    """
    q = _summed(Q, u, v)
    ax, ay, az, bx, by, bz = V[u, 0], V[u, 1], V[u, 2], V[v, 0], V[v, 1], V[v, 2]
    mx, my, mz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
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
        x = (c00 * g0 + c01 * g1 + c02 * g2) / det
        y = (c01 * g0 + c11 * g1 + c12 * g2) / det
        z = (c02 * g0 + c12 * g1 + c22 * g2) / det
        # A nearly singular quadric can put its minimum far off the edge: a spike. Keep p near the edge.
        d2 = (x - mx) ** 2 + (y - my) ** 2 + (z - mz) ** 2
        if d2 <= (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2:
            return x, y, z, _error(q, x, y, z)
    best = (ax, ay, az, _error(q, ax, ay, az))
    e = _error(q, bx, by, bz)
    if e < best[3]:
        best = (bx, by, bz, e)
    e = _error(q, mx, my, mz)
    if e < best[3]:
        best = (mx, my, mz, e)
    return best


@njit(cache=True, nogil=True)
def _slot_cost(Q, V, F, f, j):
    """Cost of face f's edge j (F[f, j] → F[f, j + 1]) where that face is its candidate slot, else ∞."""
    u, v = F[f, j], F[f, (j + 1) % 3]
    if u >= v:
        return np.inf
    return _best_point(Q, V, u, v)[3]


@njit(cache=True, nogil=True)
def _all_costs(Q, V, F, cost):
    for f in range(len(F)):
        for j in range(3):
            cost[3 * f + j] = _slot_cost(Q, V, F, f, j)


@njit(cache=True, nogil=True)
def _face_area(V, F, f):
    i, j, k = F[f, 0], F[f, 1], F[f, 2]
    ux, uy, uz = V[j, 0] - V[i, 0], V[j, 1] - V[i, 1], V[j, 2] - V[i, 2]
    wx, wy, wz = V[k, 0] - V[i, 0], V[k, 1] - V[i, 1], V[k, 2] - V[i, 2]
    return 0.5 * np.sqrt((uy * wz - uz * wy) ** 2 + (uz * wx - ux * wz) ** 2 + (ux * wy - uy * wx) ** 2)


@njit(cache=True, nogil=True)
def _total_area(V, F):
    total = 0.0
    for f in range(len(F)):
        total += _face_area(V, F, f)
    return total


@njit(cache=True, nogil=True)
def _pieces(V, F, nv):
    """Per face, its connected piece (a root vertex); per vertex root, the piece's box diagonal and area."""
    parent = vertex_roots(F, nv)
    lo = np.full((nv, 3), np.inf)
    hi = np.full((nv, 3), -np.inf)
    for v in range(nv):
        r = parent[v]
        for c in range(3):
            lo[r, c] = min(lo[r, c], V[v, c])
            hi[r, c] = max(hi[r, c], V[v, c])
    area = np.zeros(nv)
    piece = np.empty(len(F), dtype=np.int64)
    for f in range(len(F)):
        piece[f] = parent[F[f, 0]]
        area[piece[f]] += _face_area(V, F, f)
    diagonal = np.zeros(nv)
    for v in range(nv):
        if parent[v] == v and lo[v, 0] <= hi[v, 0]:
            diagonal[v] = np.sqrt(((hi[v] - lo[v]) ** 2).sum())
    return piece, diagonal, area


def _specks(V: np.ndarray, F: np.ndarray, target_faces: int, speck: float,
            edge: float | None = None) -> tuple[float, np.ndarray]:
    """The target resolution's edge (unless given: that of ``target_faces`` equilateral triangles of the mesh's
    area) and, per face, whether its piece is a speck: box diagonal below ``speck`` such edges (never the
    largest piece). With ``speck`` 0 nothing is a speck and the pieces are not looked for (a slab's
    decimation, which drops none: their per-vertex boxes and roots are about 11 MB of a 250k-face slab)."""
    if speck <= 0:
        return _target_edge(_total_area(V, F), target_faces) if edge is None else edge, np.zeros(len(F), bool)
    piece, diagonal, area = _pieces(V, F, len(V))
    if edge is None:
        edge = _target_edge(area.sum(), target_faces)
    small = diagonal < speck * edge
    small[np.argmax(area)] = False
    return edge, small[piece]


def _target_edge(area: float, target_faces: int) -> float:
    """The edge of ``target_faces`` equilateral triangles of total ``area``."""
    return float(np.sqrt(4.0 * area / (np.sqrt(3.0) * target_faces)))


@njit(cache=True, nogil=True)
def _copy_faces(src, drop, dst):
    """Copy the faces of src not dropped into dst; how many."""
    count = 0
    for f in range(len(src)):
        if not drop[f]:
            dst[count, 0], dst[count, 1], dst[count, 2] = src[f, 0], src[f, 1], src[f, 2]
            count += 1
    return count


@njit(cache=True, nogil=True)
def _first_use(F, nv):
    """New index of each vertex, in order of first use by the faces (in place on F); unused ones last."""
    new = np.full(nv, -1, dtype=np.int32)
    count = 0
    for f in range(len(F)):
        for j in range(3):
            v = F[f, j]
            if new[v] < 0:
                new[v] = count
                count += 1
            F[f, j] = new[v]
    for v in range(nv):
        if new[v] < 0:
            new[v] = count
            count += 1
    return new


@njit(cache=True, nogil=True)
def _incidence(F, nv, head, nxt):
    """Linked lists of each vertex's corners (node 3f + j) over the faces."""
    for f in range(len(F)):
        for j in range(3):
            node = 3 * f + j
            v = F[f, j]
            nxt[node] = head[v]
            head[v] = node


@njit(cache=True, nogil=True)
def _lock_border(F, head, nxt, nv, locked):
    """Lock both vertices of every edge that only one face has."""
    for a in range(nv):
        node = head[a]
        while node >= 0:
            b = F[node // 3, (node % 3 + 1) % 3]
            count = 0
            other = head[a]
            while other >= 0:
                if _has(F, other // 3, b):
                    count += 1
                other = nxt[other]
            if count == 1:
                locked[a] = True
                locked[b] = True
            node = nxt[node]


@njit(cache=True, nogil=True)
def _candidates(living, cost):
    """The finite-cost slots of the ``living`` faces (ascending) and their costs."""
    count = 0
    for f in living:
        for j in range(3):
            if cost[3 * f + j] < np.inf:
                count += 1
    slots = np.empty(count, dtype=np.int32)
    costs = np.empty(count, dtype=np.float32)
    count = 0
    for f in living:
        for j in range(3):
            c = cost[3 * f + j]
            if c < np.inf:
                slots[count] = 3 * f + j
                costs[count] = c
                count += 1
    return slots, costs


@njit(cache=True, nogil=True)
def _has(F, f, w):
    return F[f, 0] == w or F[f, 1] == w or F[f, 2] == w


@njit(cache=True, nogil=True)
def _keeps_faces(V, F, head, nxt, moving, other, px, py, pz):
    """Whether moving vertex ``moving`` to p flips or degenerates none of its faces that lack ``other``."""
    node = head[moving]
    while node >= 0:
        f = node // 3
        if not _has(F, f, other):
            k = node % 3
            i1, i2 = F[f, (k + 1) % 3], F[f, (k + 2) % 3]
            bx, by, bz = V[i1, 0], V[i1, 1], V[i1, 2]
            ux, uy, uz = V[i2, 0] - bx, V[i2, 1] - by, V[i2, 2] - bz  # the edge opposite the moving corner
            ox, oy, oz = V[moving, 0] - bx, V[moving, 1] - by, V[moving, 2] - bz
            wx, wy, wz = px - bx, py - by, pz - bz
            # normals (b→c) × (b→a) before and after a moves: same orientation as the face's own
            n0x, n0y, n0z = uy * oz - uz * oy, uz * ox - ux * oz, ux * oy - uy * ox
            n1x, n1y, n1z = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            l0 = np.sqrt(n0x * n0x + n0y * n0y + n0z * n0z)
            l1 = np.sqrt(n1x * n1x + n1y * n1y + n1z * n1z)
            if l1 <= 1e-12 * l0 or n0x * n1x + n0y * n1y + n0z * n1z < MIN_NORMAL_COSINE * l0 * l1:
                return False
        node = nxt[node]
    return True


@njit(cache=True, nogil=True)
def _has_face(F, head, nxt, a, b, c):
    """Whether a living face of vertex a also has vertices b and c."""
    node = head[a]
    while node >= 0:
        f = node // 3
        if _has(F, f, b) and _has(F, f, c):
            return True
        node = nxt[node]
    return False


@njit(cache=True, nogil=True)
def _unlink_face(F, head, nxt, w, f):
    """Remove face f's corner from vertex w's list."""
    prev = -1
    node = head[w]
    while node >= 0:
        if node // 3 == f:
            if prev < 0:
                head[w] = nxt[node]
            else:
                nxt[prev] = nxt[node]
            return
        prev = node
        node = nxt[node]


@njit(cache=True, nogil=True)
def _corner_to(F, head, nxt, x, b):
    """The node (3f + j) of x's face that traverses x → b, or -1."""
    node = head[x]
    while node >= 0:
        f, j = node // 3, node % 3
        if F[f, (j + 1) % 3] == b:
            return node
        node = nxt[node]
    return -1


@njit(cache=True, nogil=True)
def _left_fan(F, head, nxt, x, p, s, left, count):
    """Append to ``left`` x's faces on the left of the path p → x → s (counter-clockwise about x from the face
    of x → s to the face of p → x); the new count, or -1 if the fan does not close within the buffer."""
    node = _corner_to(F, head, nxt, x, s)
    while node >= 0 and count < len(left):
        f, j = node // 3, node % 3
        left[count] = f
        count += 1
        b = F[f, (j + 2) % 3]
        if b == p:
            return count
        node = _corner_to(F, head, nxt, x, b)
    return -1


@njit(cache=True, nogil=True)
def _relabel_right(F, head, nxt, x, x_new, left, start, stop):
    """Move x's corners whose face is not in left[start:stop] to the new vertex x_new."""
    node = head[x]
    keep, move = -1, -1
    while node >= 0:
        after = nxt[node]
        f = node // 3
        on_left = False
        for i in range(start, stop):
            if left[i] == f:
                on_left = True
        if on_left:
            nxt[node] = keep
            keep = node
        else:
            F[f, node % 3] = x_new
            nxt[node] = move
            move = node
        node = after
    head[x], head[x_new] = keep, move


@njit(cache=True, nogil=True)
def _add_face(F, head, nxt, alive, f, a, b, c):
    F[f, 0], F[f, 1], F[f, 2] = a, b, c
    alive[f] = True
    for j in range(3):
        node = 3 * f + j
        nxt[node] = head[F[f, j]]
        head[F[f, j]] = node


@njit(cache=True, nogil=True)
def _visit_face(F, f, seen, mark, queue, count):
    """Queue face f's unseen vertices; the new count, or −1 when the queue is full."""
    for j in range(3):
        y = F[f, j]
        if seen[y] != mark:
            if count == len(queue):
                return -1
            seen[y] = mark
            queue[count] = y
            count += 1
    return count


@njit(cache=True, nogil=True)
def _side_is_large(F, head, nxt, loop, fans, start, stop, seen, mark, queue):
    """Whether more than len(queue) vertices lie on the side of the loop that fans[start:stop] face: a cut
    that would split off a smaller piece (the cap around a low-valence vertex, a speck) is not made."""
    for i in range(3):
        seen[loop[i]] = mark
    count = 0
    for i in range(start, stop):
        count = _visit_face(F, fans[i], seen, mark, queue, count)
        if count < 0:
            return True
    i = 0
    while i < count:
        node = head[queue[i]]
        while node >= 0:
            count = _visit_face(F, node // 3, seen, mark, queue, count)
            if count < 0:
                return True
            node = nxt[node]
        i += 1
    return False


@njit(cache=True, nogil=True)
def _cut_loop(V, F, Q, head, nxt, alive, loop, n_vertices, n_faces, fans, seen, mark, queue):
    """Cut the surface along the loop of edges loop[0] → loop[1] → loop[2] → loop[0] (no face) and cap both
    sides: the loop's vertices keep their faces on its left, copies n_vertices.. take those on its right.
    Returns whether it cut: not where a fan is malformed or one side is a small piece (``_side_is_large``)."""
    bounds = np.zeros(7, dtype=np.int64)
    for i in range(6):  # fans on the left of the loop, then on its right (the reversed loop's left)
        x, p, s = loop[i % 3], loop[(i + 2) % 3], loop[(i + 1) % 3]
        count = _left_fan(F, head, nxt, x, p, s, fans, bounds[i]) if i < 3 else \
            _left_fan(F, head, nxt, x, s, p, fans, bounds[i])
        if count < 0:
            return False
        bounds[i + 1] = count
    if not (_side_is_large(F, head, nxt, loop, fans, 0, bounds[3], seen, mark, queue)
            and _side_is_large(F, head, nxt, loop, fans, bounds[3], bounds[6], seen, mark + 1, queue)):
        return False
    for i in range(3):
        x, x_new = loop[i], n_vertices + i
        _relabel_right(F, head, nxt, x, x_new, fans, bounds[i], bounds[i + 1])
        V[x_new] = V[x]
        Q[x_new] = Q[x]
    u, v, w = loop[0], loop[1], loop[2]
    _add_face(F, head, nxt, alive, n_faces, u, w, v)
    _add_face(F, head, nxt, alive, n_faces + 1, n_vertices, n_vertices + 1, n_vertices + 2)
    for i in range(3):  # part the copies: each a quarter of the way toward its own side's neighbours
        for x in (loop[i], n_vertices + i):
            _toward_neighbours(V, F, head, nxt, x, 0.25)
    for i in range(3):  # and give each its side's planes, or the two would collapse to the same points
        for x in (loop[i], n_vertices + i):
            node = head[x]
            while node >= 0:
                _add_plane(V, F, node // 3, Q, x)
                node = nxt[node]
    return True


@njit(cache=True, nogil=True)
def _toward_neighbours(V, F, head, nxt, x, t):
    """Move x the fraction t toward the mean of its faces' other corners, unless a face would flip."""
    mean = np.zeros(3)
    count = 0
    node = head[x]
    while node >= 0:
        f, j = node // 3, node % 3
        for c in (F[f, (j + 1) % 3], F[f, (j + 2) % 3]):
            mean += V[c]
            count += 1
        node = nxt[node]
    p = V[x] + t * (mean / max(count, 1) - V[x])
    if _keeps_faces(V, F, head, nxt, x, -1, p[0], p[1], p[2]):
        V[x] = p


@njit(cache=True, nogil=True)
def _refresh_costs(Q, V, F, head, nxt, cost, x):
    """Recompute the slots of the edges at x (their cost changed, and so may have which slot is the candidate)."""
    node = head[x]
    while node >= 0:
        f, k = node // 3, node % 3
        cost[node] = _slot_cost(Q, V, F, f, k)
        cost[3 * f + (k + 2) % 3] = _slot_cost(Q, V, F, f, (k + 2) % 3)
        node = nxt[node]


@njit(cache=True, nogil=True)
def _loop_length(V, u, v, w):
    return (np.sqrt(((V[u] - V[v]) ** 2).sum()) + np.sqrt(((V[v] - V[w]) ** 2).sum())
            + np.sqrt(((V[w] - V[u]) ** 2).sum()))


@njit(cache=True, nogil=True)
def _collapse_pass(V, F, Q, head, nxt, cost, alive, order, threshold, moved, locked, pass_id, stamp, seen, tick,
                   alive_count, target, sizes, max_loop):
    """Collapse the edges of ``order`` (cheapest first) that are still at most ``threshold`` and valid; cut
    the loops that block them (see the module docstring). ``sizes`` = [vertices, faces, cuts left, last mark
    of ``seen``]."""
    far = np.empty(2, dtype=np.int64)
    dead = np.empty(2, dtype=np.int64)
    common_of = np.empty(3, dtype=np.int64)
    loop = np.empty(3, dtype=np.int64)
    fans = np.empty(512, dtype=np.int64)
    queue = np.empty(SMALL_PIECE, dtype=np.int64)
    collapses = 0
    for e in order:
        if alive_count <= target:
            break
        f0 = e // 3
        if not alive[f0] or cost[e] > threshold:
            continue
        u, v = F[f0, e % 3], F[f0, (e % 3 + 1) % 3]
        if moved[u] == pass_id or moved[v] == pass_id or locked[u] or locked[v]:
            continue
        # Faces on edge (u, v) and their far corners; stamp u's neighbours.
        tick += 1
        node = head[u]
        while node >= 0:
            f = node // 3
            for j in range(3):
                stamp[F[f, j]] = tick
            node = nxt[node]
        shared = 0
        node = head[v]
        while node >= 0:
            f = node // 3
            if _has(F, f, u):
                if shared < 2:
                    dead[shared] = f
                    for j in range(3):
                        if F[f, j] != u and F[f, j] != v:
                            far[shared] = F[f, j]
                shared += 1
            node = nxt[node]
        if shared != 2:
            continue
        # Link condition: count v's neighbours (other than u) that are also u's neighbours.
        tick += 1
        common = 0
        node = head[v]
        while node >= 0:
            f = node // 3
            for j in range(3):
                w = F[f, j]
                if w != u and w != v and stamp[w] == tick - 1:
                    stamp[w] = tick  # count each common neighbour once
                    if common < 3:
                        common_of[common] = w
                    common += 1
            node = nxt[node]
        if common == 3 and sizes[2] > 0:
            w = common_of[0] + common_of[1] + common_of[2] - far[0] - far[1]
            if not locked[w] and _loop_length(V, u, v, w) <= max_loop:
                loop[0], loop[1], loop[2] = u, v, w
                sizes[3] += 2
                if _cut_loop(V, F, Q, head, nxt, alive, loop, sizes[0], sizes[1], fans, seen, sizes[3] - 1, queue):
                    for i in range(3):
                        for x in (loop[i], sizes[0] + i):
                            moved[x] = pass_id
                            _refresh_costs(Q, V, F, head, nxt, cost, x)
                    sizes[0] += 3
                    sizes[1] += 2
                    sizes[2] -= 1
                    alive_count += 2
            continue
        if common != 2:
            continue
        # Not the last two faces' worth of a tetrahedron: faces (u, a, b) and (v, a, b) on the far corners.
        if _has_face(F, head, nxt, u, far[0], far[1]) and _has_face(F, head, nxt, v, far[0], far[1]):
            continue
        px, py, pz, _ = _best_point(Q, V, u, v)
        if not (_keeps_faces(V, F, head, nxt, u, v, px, py, pz) and _keeps_faces(V, F, head, nxt, v, u, px, py, pz)):
            continue
        # Collapse v into u: unlink the two shared faces, relabel v's other corners, splice v's list onto u's.
        for s in range(2):
            alive[dead[s]] = False
            for j in range(3):
                cost[3 * dead[s] + j] = np.inf
            _unlink_face(F, head, nxt, far[s], dead[s])
            _unlink_face(F, head, nxt, u, dead[s])
            _unlink_face(F, head, nxt, v, dead[s])
        alive_count -= 2
        node = head[v]
        tail = -1
        while node >= 0:
            F[node // 3, node % 3] = u
            tail = node
            node = nxt[node]
        if tail >= 0:
            nxt[tail] = head[u]
            head[u] = head[v]
        head[v] = -1
        collapses += 1
        V[u, 0], V[u, 1], V[u, 2] = px, py, pz
        for j in range(10):
            Q[u, j] += Q[v, j]
        moved[u] = pass_id
        _refresh_costs(Q, V, F, head, nxt, cost, u)
    return alive_count, tick, collapses


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int, max_passes: int = 200,
             max_loop: float = MAX_LOOP, speck: float = SPECK, in_parts: bool = False
             ) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``faces`` to about ``target_faces`` triangles (fewer only where no valid collapse is left).

    Lengths are in edges of the target resolution (the edge of ``target_faces`` equilateral triangles of the
    input's area). ``max_loop``: the longest loop (perimeter) around a handle or neck that may be cut to let
    a collapse through (0: never cut, keep the genus). ``speck``: connected pieces whose box diagonal is
    below this are dropped, before and after (a speck of a cell or two cannot be kept in fewer than 4 faces,
    and a hull has hundreds; 0: keep every piece). ``in_parts``: a mesh of more than ``PARTS_ABOVE`` × the
    target is first reduced in four slices on threads (the module docstring; the result does not depend on the
    threads). It brings ``strata hull``'s surface closer to the full one, yet the demo's captured model, built on
    a hull decimated so, scored lower on novel views (docs/architecture.md, scale), so captures do not use it.
    """
    if target_faces <= 0:
        raise ValueError("target_faces must be positive")
    if len(faces) <= target_faces:
        return vertices, faces
    if in_parts and len(faces) > PARTS_ABOVE * target_faces:
        vertices, faces = _decimated_parts(np.asarray(vertices, dtype=np.float64), np.asarray(faces),
                                           target_faces, max_passes, max_loop)
    v, f, _ = _decimate(vertices, faces, target_faces, max_passes, max_loop, speck, False, COARSE_RATIO)
    return v, f


def _decimated_parts(vertices: np.ndarray, faces: np.ndarray, target_faces: int, max_passes: int,
                     max_loop: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh cut into ``PARTS`` slices of equal face counts along its box's longest axis (by face centroid),
    each decimated on a worker thread with its border locked to ``PART_FACTOR`` × its share of the target, and
    joined again along the borders (whose vertices no collapse moved); the mesh as it is where a slice's share
    is under ``BORDER_FACTOR`` × its border vertices. The slices are fixed, so the result does not depend on
    the number of threads."""
    centre = vertices[faces].mean(axis=1)
    axis = int(np.argmax(np.ptp(vertices, axis=0)))
    part = np.searchsorted(np.quantile(centre[:, axis], np.arange(1, PARTS) / PARTS), centre[:, axis])
    del centre
    # A border vertex is in faces of two slices; no collapse touches it, so a slice whose target is not well
    # above its border's size would have to take everything from its inside.
    lowest, highest = np.full(len(vertices), PARTS), np.full(len(vertices), -1)
    for c in range(3):
        np.minimum.at(lowest, faces[:, c], part)
        np.maximum.at(highest, faces[:, c], part)
    border = (highest > lowest) & (highest >= 0)
    share = max(4, round(PART_FACTOR * target_faces / PARTS))
    for k in range(PARTS):  # a slice's border: its vertices that a face of another slice uses
        if share < BORDER_FACTOR * np.count_nonzero(border & (lowest <= k) & (highest >= k)):
            return vertices, faces

    def reduced(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        used, local = np.unique(faces[part == k], return_inverse=True)
        v, f, origin = decimate_piece(vertices[used], local.reshape(-1, 3), share, max_passes, max_loop)
        return used, origin, v, f

    with ThreadPoolExecutor(max(1, numba.get_num_threads())) as pool:
        return join_pieces(pool.map(reduced, range(PARTS)), len(vertices))


def decimate_piece(vertices: np.ndarray, faces: np.ndarray, target_faces: int, max_passes: int = 200,
                   max_loop: float = MAX_LOOP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decimate` for an open piece of a closed surface (a slab of it): the vertices on its border
    edges stay where they are, so decimated pieces join again along their borders; no speck is dropped (a
    piece's pieces are not the surface's). Also returns, per output vertex, its index in ``vertices`` (−1
    for the copies that handle cuts make, which are never on the border)."""
    if len(faces) <= target_faces:
        return np.asarray(vertices), np.asarray(faces), np.arange(len(vertices))
    return _decimate(vertices, faces, max(1, target_faces), max_passes, max_loop, 0.0, True, PIECE_COARSE_RATIO)


def _decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int, max_passes: int, max_loop: float,
              speck: float, lock_border: bool, coarse_ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    edge, drop = _specks(vertices, faces, target_faces, speck)
    nv, nf = len(vertices), len(faces) - int(drop.sum())
    max_cuts = 0 if max_loop == 0 else max(64, nf // 64)
    F = np.empty((nf + 2 * max_cuts, 3), dtype=np.int32)
    _copy_faces(faces, drop, F)
    del drop
    # Number the vertices in the order the faces first use them, so that neighbours sit near in memory.
    renumber = _first_use(F[:nf], nv)
    V = np.empty((nv + 3 * max_cuts, 3))
    V[renumber] = vertices
    origin = np.full(len(V), -1, dtype=np.int64)
    origin[renumber] = np.arange(nv)
    Q = np.zeros((len(V), 10))
    _face_quadrics(V, F[:nf], Q)
    head = np.full(len(V), -1, dtype=np.int32)
    nxt = np.full(3 * len(F), -1, dtype=np.int32)
    _incidence(F[:nf], nv, head, nxt)
    locked = np.zeros(len(V), dtype=np.bool_)
    if lock_border:
        _lock_border(F, head, nxt, nv, locked)
    cost = np.full(3 * len(F), np.inf, dtype=np.float32)
    _all_costs(Q, V, F[:nf], cost)
    alive = np.zeros(len(F), dtype=np.bool_)
    alive[:nf] = True
    moved = np.zeros(len(V), dtype=np.int32)
    stamp = np.zeros(len(V), dtype=np.int32)
    seen = np.zeros(len(V), dtype=np.int32)
    sizes = np.array([nv, nf, max_cuts, 0], dtype=np.int64)
    alive_count, tick, widen = nf, 0, 1.0
    for pass_id in range(1, max_passes + 1):
        slots, costs = _candidates(np.flatnonzero(alive[:sizes[1]]), cost)
        needed = (alive_count - target_faces + 1) // 2
        if len(costs) == 0 or needed <= 0:
            break
        k = min(len(costs) - 1, max(0, int(needed * PASS_FRACTION * widen)))
        threshold = np.partition(costs, k)[k]
        order = _pass_order(slots, costs, threshold, alive_count <= coarse_ratio * target_faces)
        before, cuts = alive_count, sizes[2]
        alive_count, tick, collapses = _collapse_pass(V, F, Q, head, nxt, cost, alive, order, threshold, moved,
                                                      locked, pass_id, stamp, seen, tick, alive_count, target_faces,
                                                      sizes, max_loop * edge)
        if alive_count <= target_faces:
            break
        # The cheapest edges are mostly blocked by the manifold checks: look further up the costs.
        if 2 * collapses <= (before - target_faces) // 16:
            if k < len(costs) - 1:
                widen *= 4
            elif collapses == 0 and cuts == sizes[2]:
                break
    del Q, head, nxt, cost, moved, stamp, seen, locked
    V, F, origin = _compact(V, F[:sizes[1]][alive[:sizes[1]]], origin)
    if speck > 0:  # the pieces that cuts split off and collapses shrank
        _, drop = _specks(V, F, target_faces, speck, edge)
        if drop.any():
            V, F, origin = _compact(V, F[~drop], origin)
    return V, F, origin


def _compact(V: np.ndarray, F: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices that faces use, the faces renumbered to them, and their origins."""
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    return V[used], (np.cumsum(used) - 1)[F], origin[used]


def _pass_order(slots: np.ndarray, costs: np.ndarray, threshold: float, by_cost: bool) -> np.ndarray:
    """The slots of cost at most ``threshold``: cheapest first, or (coarse passes) in memory order."""
    picked = np.flatnonzero(costs <= threshold)
    return slots[picked[np.argsort(costs[picked], kind="stable")]] if by_cost else slots[picked]
