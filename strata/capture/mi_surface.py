"""Surface extraction from a marching-intersections hull: marching cubes on the stored crossings (§3.2.2).

Grid point p is inside when at least two of the three rays through it (one per family) hold it in an
interval: the families agree except where floating point or the line cache puts a crossing on the other
side of a sample, and the majority settles those points. A cube edge with endpoints of different occupancy
gets its vertex at the exact crossing that its own ray stores inside the edge, so no interpolation happens
there (the thesis's point: MI keeps what marching cubes needs). Only where that ray disagrees with the
majority (no crossing of the right kind inside the edge) is the vertex put at the edge midpoint; such
edges are counted.

The cube table is generated, not copied: on each cube face the crossings are joined in pairs so that
inside corners are always separated (an ambiguous face, two diagonal inside corners, gets two segments),
segments run entry → exit going counter-clockwise as seen from outside the cube, and the closed loops
they form are fanned into triangles. Because the rule on a face depends only on that face's four corners,
the two cubes sharing a face agree on its segments, so the surface is watertight and every vertex (on an
edge shared by four cubes) has one disc of faces around it: a closed 2-manifold. Only cubes near the
surface are visited: those touching an edge where some ray stores a crossing, grown across mixed faces
until closed, so the work is O(surface), never O(N³). Samples outside the grid count as outside, so the
surface is closed even where the object meets the box. Inner shells (cavities, which a visual hull cannot
have) are removed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from numba import njit, prange
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from strata.capture.marching_intersections import MIHull

# Corner c of a cube sits at offset (c & 1, c >> 1 & 1, c >> 2 & 1).
CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.int64)
EDGES = [(c, c | (1 << a), a) for a in range(3) for c in range(8) if not c & (1 << a)]
EDGE_AXIS = np.array([a for _, _, a in EDGES], dtype=np.int64)
EDGE_ORIGIN = np.array([CORNERS[c0] for c0, _, _ in EDGES], dtype=np.int64)


def _faces() -> list[list[int]]:
    """Corner cycles of the 6 faces, counter-clockwise as seen from outside the cube."""
    faces = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, 1):
            cyc = []
            for ub, uc in ((0, 0), (1, 0), (1, 1), (0, 1)):  # ccw about +e_a, since e_b × e_c = e_a
                corner = [0, 0, 0]
                corner[a], corner[b], corner[c] = side, ub, uc
                cyc.append(corner[0] | corner[1] << 1 | corner[2] << 2)
            faces.append(cyc if side == 1 else cyc[::-1])
    return faces


FACES = _faces()


def _edge_index(c0: int, c1: int) -> int:
    lo, hi = min(c0, c1), max(c0, c1)
    return next(i for i, (e0, e1, _) in enumerate(EDGES) if (e0, e1) == (lo, hi))


@cache
def triangle_table() -> tuple[np.ndarray, np.ndarray]:
    """(counts (256,), edges (256, 12, 3)): the triangles of each corner configuration, as cube edges."""
    counts = np.zeros(256, dtype=np.int64)
    table = np.zeros((256, 12, 3), dtype=np.int64)
    for config in range(256):
        inside = [(config >> c) & 1 for c in range(8)]
        successor = {}
        for cyc in FACES:
            # Crossings going ccw: entry (out → in) and exit (in → out), each on a face edge.
            events = []
            for k in range(4):
                q0, q1 = cyc[k], cyc[(k + 1) % 4]
                if inside[q0] != inside[q1]:
                    events.append(("entry" if inside[q1] else "exit", _edge_index(q0, q1)))
            for k, (kind, edge) in enumerate(events):
                if kind == "entry":  # pair with the next exit ccw: inside corners stay separated
                    successor[edge] = next(e for kd, e in events[k + 1:] + events[:k] if kd == "exit")
        tris = []
        remaining = dict(successor)
        while remaining:
            start, nxt = remaining.popitem()
            loop = [start]
            while nxt != start:
                loop.append(nxt)
                nxt = remaining.pop(nxt)
            tris += [(loop[0], loop[i], loop[i + 1]) for i in range(1, len(loop) - 1)]
        counts[config] = len(tris)
        if tris:
            table[config, : len(tris)] = tris
    return counts, table


# ---------------------------------------------------------------------------------------------------------
# Occupancy queries on the ray families.


@njit(cache=True, inline="always")
def _ray_inside(offsets, bounds, r, s):
    lo, hi = offsets[r], offsets[r + 1]
    while lo < hi:  # first interval with s_out > s
        mid = (lo + hi) // 2
        if bounds[mid, 1] <= s:
            lo = mid + 1
        else:
            hi = mid
    return lo < offsets[r + 1] and bounds[lo, 0] <= s


@njit(cache=True)
def _occupied(i, j, k, n, lo, h, off0, b0, off1, b1, off2, b2):
    """Majority vote of the three rays through grid point (i, j, k); outside the grid is outside."""
    if i < 0 or j < 0 or k < 0 or i >= n or j >= n or k >= n:
        return False
    votes = 0
    votes += _ray_inside(off0, b0, j * n + k, lo[0] + i * h[0])  # x-ray at (y, z) = (j, k)
    votes += _ray_inside(off1, b1, k * n + i, lo[1] + j * h[1])  # y-ray at (z, x) = (k, i)
    votes += _ray_inside(off2, b2, i * n + j, lo[2] + k * h[2])  # z-ray at (x, y) = (i, j)
    return votes >= 2


@njit(cache=True)
def _cell_coords(cell, n):
    m = n + 1
    return cell % m - 1, (cell // m) % m - 1, cell // (m * m) - 1


@njit(cache=True, parallel=True)
def _cell_configs(cells, n, lo, h, off0, b0, off1, b1, off2, b2, corners):
    configs = np.zeros(len(cells), dtype=np.int64)
    for q in prange(len(cells)):
        i, j, k = _cell_coords(cells[q], n)
        cfg = 0
        for c in range(8):
            if _occupied(i + corners[c, 0], j + corners[c, 1], k + corners[c, 2], n, lo, h,
                         off0, b0, off1, b1, off2, b2):
                cfg |= 1 << c
        configs[q] = cfg
    return configs


@njit(cache=True)
def _mixed_face_neighbours(cells, configs, n):
    """Ids of the cells across every face of these cells whose four corners are not all alike."""
    m = n + 1
    out = np.empty(6 * len(cells), dtype=np.int64)
    count = 0
    # face masks: corners with bit a == side
    for q in range(len(cells)):
        cfg = configs[q]
        if cfg == 0 or cfg == 255:
            continue
        i, j, k = _cell_coords(cells[q], n)
        for a in range(3):
            for side in range(2):
                face_bits = 0
                for c in range(8):
                    if ((c >> a) & 1) == side:
                        face_bits |= 1 << c
                vals = cfg & face_bits
                if vals == 0 or vals == face_bits:
                    continue
                ni, nj, nk = i, j, k
                step = 1 if side == 1 else -1
                if a == 0:
                    ni += step
                elif a == 1:
                    nj += step
                else:
                    nk += step
                if -1 <= ni < n and -1 <= nj < n and -1 <= nk < n:
                    out[count] = (ni + 1) + m * ((nj + 1) + m * (nk + 1))
                    count += 1
    return out[:count]


def _crossing_cells(hull: MIHull) -> np.ndarray:
    """Cells around every grid edge that holds a stored crossing."""
    grid = hull.grid
    n, m = grid.n, grid.n + 1
    cells = []
    for family in hull.families:
        a = family.axis
        counts = np.diff(family.offsets)
        rays = np.repeat(np.arange(n * n), counts)
        for col in (0, 1):
            s = family.bounds[:, col]
            ia = np.floor((s - grid.lo[a]) / grid.spacing[a]).astype(np.int64)  # edge from sample ia to ia+1
            ok = (ia >= -1) & (ia < n)
            ia, r = ia[ok], rays[ok]
            jb, kc = r // n, r % n
            for db in (-1, 0):
                for dc in (-1, 0):
                    idx = [None, None, None]
                    idx[a], idx[(a + 1) % 3], idx[(a + 2) % 3] = ia, jb + db, kc + dc
                    keep = np.all([(v >= -1) & (v < n) for v in idx], axis=0)
                    cells.append(((idx[0] + 1) + m * ((idx[1] + 1) + m * (idx[2] + 1)))[keep])
    return np.unique(np.concatenate(cells))


@njit(cache=True, parallel=True)
def _emit_edges(cells, configs, tri_counts, tri_edges, edge_axis, edge_origin, n, first):
    """Global edge ids of every triangle corner (three per triangle)."""
    m = n + 2
    out = np.empty((first[-1], 3), dtype=np.int64)
    for q in prange(len(cells)):
        i, j, k = _cell_coords(cells[q], n)
        cfg = configs[q]
        for t in range(tri_counts[cfg]):
            for v in range(3):
                e = tri_edges[cfg, t, v]
                gi = i + edge_origin[e, 0] + 1
                gj = j + edge_origin[e, 1] + 1
                gk = k + edge_origin[e, 2] + 1
                out[first[q] + t, v] = ((edge_axis[e] * m + gi) * m + gj) * m + gk
    return out


@njit(cache=True, parallel=True)
def _edge_vertices(edge_ids, n, lo, h, off0, b0, off1, b1, off2, b2):
    """Vertex position for each unique grid edge: the stored crossing of the edge's own ray, else midpoint."""
    m = n + 2
    verts = np.empty((len(edge_ids), 3))
    interpolated = np.zeros(len(edge_ids), dtype=np.bool_)
    for q in prange(len(edge_ids)):
        e = edge_ids[q]
        gk = e % m - 1
        gj = (e // m) % m - 1
        gi = (e // (m * m)) % m - 1
        a = e // (m * m * m)
        p = np.array([gi, gj, gk])
        for d in range(3):
            verts[q, d] = lo[d] + p[d] * h[d]
        start_inside = _occupied(gi, gj, gk, n, lo, h, off0, b0, off1, b1, off2, b2)
        s0 = lo[a] + p[a] * h[a]
        s1 = s0 + h[a]
        if a == 0:
            jb, kc, offs, bnds = gj, gk, off0, b0
        elif a == 1:
            jb, kc, offs, bnds = gk, gi, off1, b1
        else:
            jb, kc, offs, bnds = gi, gj, off2, b2
        found = False
        if 0 <= jb < n and 0 <= kc < n:
            r = jb * n + kc
            col = 1 if start_inside else 0  # leaving the object: an interval end; entering: a start
            for t in range(offs[r], offs[r + 1]):
                s = bnds[t, col]
                if s0 < s <= s1:
                    verts[q, a] = s
                    found = True
                    break
        if not found:
            verts[q, a] = s0 + 0.5 * h[a]
            interpolated[q] = True
    return verts, interpolated


@dataclass
class HullSurface:
    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64, outward-oriented
    cells_visited: int
    interpolated_vertices: int
    cavities_removed: int


def extract_surface(hull: MIHull) -> HullSurface:
    """Triangle mesh of the hull's boundary (see the module docstring)."""
    grid = hull.grid
    n = grid.n
    lo, h = grid.lo.astype(np.float64), grid.spacing.astype(np.float64)
    fam = hull.families
    rays = (fam[0].offsets, fam[0].bounds, fam[1].offsets, fam[1].bounds, fam[2].offsets, fam[2].bounds)
    tri_counts, tri_edges = triangle_table()
    cells = _crossing_cells(hull)
    configs = _cell_configs(cells, n, lo, h, *rays, CORNERS)
    frontier_cells, frontier_configs = cells, configs
    while True:  # grow across mixed faces until every mixed cell is in the set
        neigh = np.unique(_mixed_face_neighbours(frontier_cells, frontier_configs, n))
        new = neigh[~np.isin(neigh, cells, assume_unique=True)]
        if new.size == 0:
            break
        new_configs = _cell_configs(new, n, lo, h, *rays, CORNERS)
        cells = np.concatenate([cells, new])
        configs = np.concatenate([configs, new_configs])
        order = np.argsort(cells)
        cells, configs = cells[order], configs[order]
        frontier_cells, frontier_configs = new, new_configs
    mixed = (configs != 0) & (configs != 255)
    cells, configs = cells[mixed], configs[mixed]
    first = np.concatenate([[0], np.cumsum(tri_counts[configs])])
    corner_edges = _emit_edges(cells, configs, tri_counts, tri_edges, EDGE_AXIS, EDGE_ORIGIN, n, first)
    edge_ids, faces = np.unique(corner_edges, return_inverse=True)
    vertices, interpolated = _edge_vertices(edge_ids, n, lo, h, *rays)
    faces = faces.reshape(-1, 3)
    if _signed_volumes(vertices, faces).sum() < 0:
        faces = faces[:, ::-1].copy()
    vertices, faces, cavities = _drop_cavities(vertices, faces)
    return HullSurface(vertices, faces, len(cells), int(interpolated.sum()), cavities)


def _signed_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-face signed volume of the tetrahedron (origin, face): their sum is the enclosed volume."""
    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return np.einsum("ij,ij->i", v0, np.cross(v1, v2)) / 6.0


def _drop_cavities(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove closed components of negative volume: inner shells around cavities.

    A true visual hull has no cavity: a carved point lies on a background pixel's viewing ray, and the whole
    ray is carved, so the point is joined to the outside. Cavities in the sampled hull are grid aliases of
    carvings thinner than a cell (a tunnel seen at a grazing angle); dropping them keeps the outer surface.
    """
    incidence = coo_matrix((np.ones(faces.size), (np.repeat(np.arange(len(faces)), 3), faces.ravel())),
                           shape=(len(faces), len(vertices))).tocsr()
    n_comp, vertex_comp = connected_components(incidence.T @ incidence, directed=False)
    face_comp = vertex_comp[faces[:, 0]]
    volume = np.bincount(face_comp, weights=_signed_volumes(vertices, faces), minlength=n_comp)
    keep_face = volume[face_comp] > 0
    used = np.zeros(len(vertices), dtype=bool)
    used[faces[keep_face].ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces[keep_face]], int(np.count_nonzero(volume < 0))
