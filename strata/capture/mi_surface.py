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

import itertools
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache

import numba
import numpy as np
from numba import njit, prange

from strata.capture.marching_intersections import MIHull
from strata.core.components import vertex_roots
from strata.core.mesh import join_pieces
from strata.core.profile import release_freed_memory

# Corner c of a cube sits at offset (c & 1, c >> 1 & 1, c >> 2 & 1).
CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.int64)
EDGES = [(c, c | (1 << a), a) for a in range(3) for c in range(8) if not c & (1 << a)]
EDGE_AXIS = np.array([a for _, _, a in EDGES], dtype=np.int64)
EDGE_ORIGIN = np.array([CORNERS[c0] for c0, _, _ in EDGES], dtype=np.int64)
EDGE_CORNERS = np.array([(c0, c1) for c0, c1, _ in EDGES], dtype=np.int64)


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


@njit(cache=True, inline="always")
def _cell_id(ci, cj, ck, m):
    """Cells (ci, cj, ck) ∈ [-1, N-1]³ numbered slab by slab along x; m = N + 1."""
    return ((ci + 1) * m + (cj + 1)) * m + (ck + 1)


@njit(cache=True, inline="always")
def _cell_coords(cell, m):
    return cell // (m * m) - 1, (cell // m) % m - 1, cell % m - 1


@njit(cache=True)
def _cell_config(ci, cj, ck, n, lo, h, off0, b0, off1, b1, off2, b2, corners):
    cfg = 0
    for c in range(8):
        if _occupied(ci + corners[c, 0], cj + corners[c, 1], ck + corners[c, 2], n, lo, h,
                     off0, b0, off1, b1, off2, b2):
            cfg |= 1 << c
    return cfg


@njit(cache=True, inline="always")
def _edge_cell(s, lo, h):
    """Index i of the grid edge [lo + i h, lo + (i+1) h) holding parameter s."""
    return math.floor((s - lo) / h)


@njit(cache=True)
def _bucket_x_crossings(n, lo, h, off0, b0):
    """Rays of the x-family crossings, grouped by slab (the x index of the edge holding them, plus one)."""
    counts = np.zeros(n + 2, dtype=np.int64)
    for r in range(n * n):
        for t in range(off0[r], off0[r + 1]):
            for col in range(2):
                ia = _edge_cell(b0[t, col], lo[0], h[0])
                if -1 <= ia < n:
                    counts[ia + 2] += 1
    starts = np.cumsum(counts)
    rays = np.empty(starts[-1], dtype=np.int64)
    fill = starts.copy()
    for r in range(n * n):
        for t in range(off0[r], off0[r + 1]):
            for col in range(2):
                ia = _edge_cell(b0[t, col], lo[0], h[0])
                if -1 <= ia < n:
                    rays[fill[ia + 1]] = r
                    fill[ia + 1] += 1
    return starts, rays


@njit(cache=True)
def _slab_capacity(n, x_starts, off1, off2):
    """Upper bound on the candidate cells of each slab (4 per x crossing, 2 per y or z crossing)."""
    per_x1 = np.zeros(n, dtype=np.int64)  # crossings on y-rays at each x index
    per_x2 = np.zeros(n, dtype=np.int64)  # crossings on z-rays at each x index
    for r in range(n * n):
        per_x1[r % n] += 2 * (off1[r + 1] - off1[r])  # y-ray r = z·N + x
        per_x2[r // n] += 2 * (off2[r + 1] - off2[r])  # z-ray r = x·N + y
    cap = np.empty(n + 1, dtype=np.int64)
    for si in range(n + 1):
        ci = si - 1
        c = 4 * (x_starts[si + 1] - x_starts[si])
        for x in (ci, ci + 1):
            if 0 <= x < n:
                c += 2 * (per_x1[x] + per_x2[x])
        cap[si] = c
    return np.concatenate((np.zeros(1, dtype=np.int64), np.cumsum(cap)))


@njit(cache=True, inline="always")
def _stamp(cj, ck, n, stamp, cand, base, count):
    m = n + 1
    if -1 <= cj < n and -1 <= ck < n:
        code = (cj + 1) * m + (ck + 1)
        if not stamp[code]:
            stamp[code] = True
            cand[base + count] = code
            return count + 1
    return count


@njit(cache=True, parallel=True)
def _slab_candidates(n, lo, h, off0, b0, off1, b1, off2, b2, corners, x_starts, x_rays, cap_off):
    """Per slab, the sorted codes (cj, ck) of cells touching a stored crossing, and their configurations."""
    m = n + 1
    cand = np.empty(cap_off[-1], dtype=np.int32)
    configs = np.zeros(cap_off[-1], dtype=np.uint8)
    counts = np.zeros(n + 1, dtype=np.int64)
    for si in prange(n + 1):
        ci = si - 1
        base = cap_off[si]
        stamp = np.zeros(m * m, dtype=np.bool_)
        count = 0
        for q in range(x_starts[si], x_starts[si + 1]):
            r = x_rays[q]
            j, k = r // n, r % n
            for dj in (-1, 0):
                for dk in (-1, 0):
                    count = _stamp(j + dj, k + dk, n, stamp, cand, base, count)
        for x in (ci, ci + 1):
            if x < 0 or x >= n:
                continue
            for z in range(n):  # y-rays through x: cells (ci, edge y index, z - 1 .. z)
                r = z * n + x
                for t in range(off1[r], off1[r + 1]):
                    for col in range(2):
                        ia = _edge_cell(b1[t, col], lo[1], h[1])
                        count = _stamp(ia, z - 1, n, stamp, cand, base, count)
                        count = _stamp(ia, z, n, stamp, cand, base, count)
            for y in range(n):  # z-rays through x: cells (ci, y - 1 .. y, edge z index)
                r = x * n + y
                for t in range(off2[r], off2[r + 1]):
                    for col in range(2):
                        ia = _edge_cell(b2[t, col], lo[2], h[2])
                        count = _stamp(y - 1, ia, n, stamp, cand, base, count)
                        count = _stamp(y, ia, n, stamp, cand, base, count)
        cand[base:base + count] = np.sort(cand[base:base + count])
        # A grid point is a corner of up to four of the slab's cells: vote once per point, on the slab's two
        # planes of points (0 unknown, 1 outside, 2 inside).
        known = np.zeros((2, (n + 2) * (n + 2)), dtype=np.uint8)
        for q in range(base, base + count):
            cj, ck = cand[q] // m - 1, cand[q] % m - 1
            cfg = 0
            for c in range(8):
                di, j, k = corners[c, 0], cj + corners[c, 1], ck + corners[c, 2]
                point = (j + 1) * (n + 2) + k + 1
                if known[di, point] == 0:
                    known[di, point] = 2 if _occupied(ci + di, j, k, n, lo, h, off0, b0, off1, b1, off2, b2) else 1
                if known[di, point] == 2:
                    cfg |= 1 << c
            configs[q] = cfg
        counts[si] = count
    return cand, configs, counts


@njit(cache=True, inline="always")
def _in_slab(code, cand, start, stop):
    lo, hi = start, stop
    while lo < hi:
        mid = (lo + hi) // 2
        if cand[mid] < code:
            lo = mid + 1
        else:
            hi = mid
    return lo < stop and cand[lo] == code


@njit(cache=True)
def _across_mixed_faces(ci, cj, ck, cfg, n, out):
    """Cells (inside the grid) across each face of cell (ci, cj, ck) whose four corners are not alike."""
    count = 0
    for a in range(3):
        for side in range(2):
            bits = 0
            for c in range(8):
                if ((c >> a) & 1) == side:
                    bits |= 1 << c
            if (cfg & bits) == 0 or (cfg & bits) == bits:
                continue
            out[count, 0], out[count, 1], out[count, 2] = ci, cj, ck
            out[count, a] += 1 if side == 1 else -1
            if -1 <= out[count, a] < n:
                count += 1
    return count


@njit(cache=True)
def _slab_missing(si, n, cand, configs, counts, cap_off, missing):
    """Mark in ``missing`` (a bit per face of each candidate of slab si, in ``_across_mixed_faces``' order) the
    cells across a mixed face that are not candidates themselves; how many."""
    m = n + 1
    ci = si - 1
    found = 0
    across = np.empty((6, 3), dtype=np.int64)
    for q in range(cap_off[si], cap_off[si] + counts[si]):
        cfg = configs[q]
        if cfg == 0 or cfg == 255:
            continue
        cj, ck = cand[q] // m - 1, cand[q] % m - 1
        for t in range(_across_mixed_faces(ci, cj, ck, cfg, n, across)):
            ni, nj, nk = across[t, 0], across[t, 1], across[t, 2]
            sj = ni + 1
            if not _in_slab((nj + 1) * m + (nk + 1), cand, cap_off[sj], cap_off[sj] + counts[sj]):
                missing[q] |= 1 << t
                found += 1
    return found


@njit(cache=True, parallel=True)
def _missing_neighbours(n, cand, configs, counts, cap_off):
    """Global ids of cells across a mixed face of a candidate that are not candidates (with repeats).

    They exist only where the ray families disagree about a sample; growing into them keeps the surface
    closed. The search marks them (one pass), then only the marked candidates are visited again.
    """
    m = n + 1
    found = np.zeros(n + 2, dtype=np.int64)
    missing = np.zeros(len(cand), dtype=np.uint8)
    for si in prange(n + 1):
        found[si + 1] = _slab_missing(si, n, cand, configs, counts, cap_off, missing)
    starts = np.cumsum(found)
    out = np.empty(starts[-1], dtype=np.int64)
    for si in prange(n + 1):
        if found[si + 1] == 0:
            continue
        o = starts[si]
        across = np.empty((6, 3), dtype=np.int64)
        for q in range(cap_off[si], cap_off[si] + counts[si]):
            if missing[q] == 0:
                continue
            cj, ck = cand[q] // m - 1, cand[q] % m - 1
            for t in range(_across_mixed_faces(si - 1, cj, ck, configs[q], n, across)):
                if missing[q] >> t & 1:
                    out[o] = _cell_id(across[t, 0], across[t, 1], across[t, 2], m)
                    o += 1
    return out


@njit(cache=True, parallel=True)
def _are_candidates(cells, n, cand, counts, cap_off):
    m = n + 1
    out = np.empty(len(cells), dtype=np.bool_)
    for q in prange(len(cells)):
        si = cells[q] // (m * m)
        out[q] = _in_slab(cells[q] % (m * m), cand, cap_off[si], cap_off[si] + counts[si])
    return out


@njit(cache=True, parallel=True)
def _cell_configs(cells, n, lo, h, off0, b0, off1, b1, off2, b2, corners):
    configs = np.zeros(len(cells), dtype=np.uint8)
    for q in prange(len(cells)):
        ci, cj, ck = _cell_coords(cells[q], n + 1)
        configs[q] = _cell_config(ci, cj, ck, n, lo, h, off0, b0, off1, b1, off2, b2, corners)
    return configs


@njit(cache=True)
def _mixed_face_neighbours(cells, configs, n):
    """Global ids of the cells across every mixed face of the given cells."""
    m = n + 1
    out = np.empty(6 * len(cells), dtype=np.int64)
    count = 0
    across = np.empty((6, 3), dtype=np.int64)
    for q in range(len(cells)):
        cfg = configs[q]
        if cfg == 0 or cfg == 255:
            continue
        ci, cj, ck = _cell_coords(cells[q], m)
        for t in range(_across_mixed_faces(ci, cj, ck, cfg, n, across)):
            out[count] = _cell_id(across[t, 0], across[t, 1], across[t, 2], m)
            count += 1
    return out[:count]


@njit(cache=True)
def _mixed_cells(n, cand, configs, counts, cap_off):
    """Global ids and configurations of every mixed candidate cell, slab by slab."""
    m = n + 1
    total = 0
    for si in range(n + 1):
        for q in range(cap_off[si], cap_off[si] + counts[si]):
            if configs[q] != 0 and configs[q] != 255:
                total += 1
    ids = np.empty(total, dtype=np.int64)
    cfgs = np.empty(total, dtype=np.uint8)
    w = 0
    for si in range(n + 1):
        for q in range(cap_off[si], cap_off[si] + counts[si]):
            if configs[q] != 0 and configs[q] != 255:
                ids[w] = (si * m + cand[q] // m) * m + cand[q] % m
                cfgs[w] = configs[q]
                w += 1
    return ids, cfgs


@njit(cache=True, nogil=True)
def _emit(cells, configs, tri_counts, tri_edges, edges, edge_axis, edge_origin, n, lo, h, first,
          off0, b0, off1, b1, off2, b2, bases, keys):
    """Vertex keys of every triangle corner into ``keys`` (cell q's triangles from row first[q]): a stored
    crossing's id (≥ 0), or −1 − (edge code) for an edge whose own ray stores no crossing of the right kind
    (its vertex goes to the edge midpoint). Serial and free of the GIL: runs of cells go to threads."""
    m = n + 1
    me = n + 2
    for q in range(len(cells)):
        ci, cj, ck = _cell_coords(cells[q], m)
        cfg = configs[q]
        for t in range(tri_counts[cfg]):
            for v in range(3):
                e = tri_edges[cfg, t, v]
                a = edge_axis[e]
                gi, gj, gk = ci + edge_origin[e, 0], cj + edge_origin[e, 1], ck + edge_origin[e, 2]
                start_inside = (cfg >> edges[e, 0]) & 1
                key = -1 - (((a * me + gi + 1) * me + gj + 1) * me + gk + 1)
                if a == 0:
                    jb, kc, pa, offs, bnds = gj, gk, gi, off0, b0
                elif a == 1:
                    jb, kc, pa, offs, bnds = gk, gi, gj, off1, b1
                else:
                    jb, kc, pa, offs, bnds = gi, gj, gk, off2, b2
                if 0 <= jb < n and 0 <= kc < n:
                    r = jb * n + kc
                    col = 1 if start_inside else 0  # leaving the object: an interval end; entering: a start
                    s0 = lo[a] + pa * h[a]
                    s1 = s0 + h[a]
                    lo_t, hi_t = offs[r], offs[r + 1]
                    while lo_t < hi_t:  # first bound of this kind beyond s0
                        mid = (lo_t + hi_t) // 2
                        if bnds[mid, col] <= s0:
                            lo_t = mid + 1
                        else:
                            hi_t = mid
                    if lo_t < offs[r + 1] and bnds[lo_t, col] <= s1:
                        key = bases[a] + 2 * lo_t + col
                keys[first[q] + t, v] = key


@njit(cache=True, nogil=True)
def _distinct(keys):
    """The sorted distinct values of ``keys`` and, per entry, its index among them (int32): np.unique's
    values and inverse in about half its memory, and free of the GIL."""
    order = np.argsort(keys)
    inverse = np.empty(len(keys), dtype=np.int32)
    count = 0
    for i in range(len(order)):
        if i == 0 or keys[order[i]] != keys[order[i - 1]]:
            count += 1
        inverse[order[i]] = count - 1
    values = np.empty(count, dtype=keys.dtype)
    for i in range(len(order)):
        values[inverse[order[i]]] = keys[order[i]]
    return values, inverse


@njit(cache=True)
def _index_vertices(keys, n_crossings):
    """Turn vertex keys into vertex indices, in place: used crossings first (by id), then edge midpoints."""
    used = np.zeros(n_crossings, dtype=np.bool_)
    n_mid = 0
    for f in range(len(keys)):
        for v in range(3):
            if keys[f, v] >= 0:
                used[keys[f, v]] = True
            else:
                n_mid += 1
    mids = np.empty(n_mid, dtype=np.int64)
    w = 0
    for f in range(len(keys)):
        for v in range(3):
            if keys[f, v] < 0:
                mids[w] = -1 - keys[f, v]
                w += 1
    mids = np.unique(mids)
    remap = np.cumsum(used) - 1
    n_used = remap[-1] + 1 if n_crossings else 0
    for f in range(len(keys)):
        for v in range(3):
            k = keys[f, v]
            keys[f, v] = remap[k] if k >= 0 else n_used + np.searchsorted(mids, -1 - k)
    return keys, np.flatnonzero(used), mids


@njit(cache=True, nogil=True)
def _crossing_positions(ids, n, lo, h, off0, b0, off1, b1, off2, b2, bases, out):
    """World positions of stored crossings, by id (family base + 2 · interval + column), into ``out``."""
    for q in range(len(ids)):
        cid = ids[q]
        a = 2 if cid >= bases[2] else (1 if cid >= bases[1] else 0)
        t, col = (cid - bases[a]) // 2, (cid - bases[a]) % 2
        offs, bnds = (off0, b0) if a == 0 else ((off1, b1) if a == 1 else (off2, b2))
        lo_r, hi_r = 0, len(offs) - 1  # the ray owning interval t: offs[r] <= t < offs[r + 1]
        while hi_r - lo_r > 1:
            mid = (lo_r + hi_r) // 2
            if offs[mid] <= t:
                lo_r = mid
            else:
                hi_r = mid
        b, c = (a + 1) % 3, (a + 2) % 3
        out[q, a] = bnds[t, col]
        out[q, b] = lo[b] + (lo_r // n) * h[b]
        out[q, c] = lo[c] + (lo_r % n) * h[c]


@njit(cache=True, nogil=True)
def _midpoints(codes, n, lo, h, out):
    """Edge midpoints, into ``out``, for the vertex keys −1 − code of edges without their own crossing."""
    me = n + 2
    for q in range(len(codes)):
        e = codes[q]
        gk = e % me - 1
        gj = (e // me) % me - 1
        gi = (e // (me * me)) % me - 1
        a = e // (me * me * me)
        out[q, 0] = lo[0] + gi * h[0]
        out[q, 1] = lo[1] + gj * h[1]
        out[q, 2] = lo[2] + gk * h[2]
        out[q, a] += 0.5 * h[a]


@njit(cache=True)
def _drop_cavities(vertices, faces):
    """Remove the closed components of negative volume (inner shells), compacting the arrays in place.

    A true visual hull has no cavity: a carved point lies on a background pixel's viewing ray, and the whole
    ray is carved, so the point is joined to the outside. Cavities in the sampled hull are grid aliases of
    carvings thinner than a cell (a tunnel seen at a grazing angle). Components are found by union-find
    over shared vertices; a component's volume is the sum of its faces' signed tetrahedra (origin, face).
    """
    parent = vertex_roots(faces, len(vertices))
    volume = np.zeros(len(vertices))
    for f in range(len(faces)):
        a, b, c = vertices[faces[f, 0]], vertices[faces[f, 1]], vertices[faces[f, 2]]
        volume[parent[faces[f, 0]]] += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                                        + a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0
    cavities = 0
    for v in range(len(vertices)):
        if parent[v] == v and volume[v] < 0:
            cavities += 1
    if cavities == 0:
        return vertices, faces, 0
    used = np.zeros(len(vertices), dtype=np.bool_)
    kept = 0
    for f in range(len(faces)):
        if volume[parent[faces[f, 0]]] > 0:
            for v in range(3):
                used[faces[f, v]] = True
                faces[kept, v] = faces[f, v]
            kept += 1
    remap = np.cumsum(used) - 1
    for v in range(len(vertices)):
        if used[v]:
            vertices[remap[v]] = vertices[v]
    for f in range(kept):
        for v in range(3):
            faces[f, v] = remap[faces[f, v]]
    return vertices[: remap[-1] + 1], faces[:kept], cavities


@dataclass
class HullSurface:
    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64, outward-oriented
    cells_visited: int
    interpolated_vertices: int
    cavities_removed: int


# A slab reducer: (vertices, faces, the slab's share of all faces) → (vertices, faces, per output vertex its
# index in the slab's vertices, or −1 for a new one). It must keep the slab's border edges as they are. It runs
# on worker threads, one per numba thread, several slabs at once: it may share no state between calls, and
# gains from the threads only where it releases the GIL (numba's nogil kernels do).
SlabReducer = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
SLAB_FACES = 250_000  # triangles per slab when the surface is streamed, and per thread's run when not


def extract_surface(hull: MIHull, reduce: SlabReducer | None = None) -> HullSurface:
    """Triangle mesh of the hull's boundary (see the module docstring).

    With ``reduce`` the surface is made in slabs of about ``SLAB_FACES`` triangles (runs of cells in x
    order), each made and handed to ``reduce`` (a decimation that keeps the slab's border) on a worker thread,
    at most one slab per numba thread at a time, and the reduced slabs are joined in order along their
    borders, whose vertices are the same stored crossings in both: the full-resolution mesh is never held
    whole, and the result is the joined, reduced surface, the same for any number of threads. Without it the
    same runs of cells are emitted on the threads into one array.
    """
    grid = hull.grid
    n = grid.n
    lo, h = grid.lo.astype(np.float64), grid.spacing.astype(np.float64)
    fam = hull.families
    rays = (fam[0].offsets, fam[0].bounds, fam[1].offsets, fam[1].bounds, fam[2].offsets, fam[2].bounds)
    tri_counts, tri_edges = triangle_table()
    x_starts, x_rays = _bucket_x_crossings(n, lo, h, rays[0], rays[1])
    cap_off = _slab_capacity(n, x_starts, rays[2], rays[4])
    cand, configs, counts = _slab_candidates(n, lo, h, *rays, CORNERS, x_starts, x_rays, cap_off)
    del x_rays
    extra = np.unique(_missing_neighbours(n, cand, configs, counts, cap_off))
    cells, cell_configs = _mixed_cells(n, cand, configs, counts, cap_off)
    visited = int(counts.sum())
    # Rare: grow into cells that no stored crossing pointed at, until no mixed face leads outside the set.
    grown, grown_configs, added = [cells], [cell_configs], np.empty(0, dtype=np.int64)
    while extra.size:
        extra_configs = _cell_configs(extra, n, lo, h, *rays, CORNERS)
        visited += extra.size
        added = np.union1d(added, extra)
        mixed = (extra_configs != 0) & (extra_configs != 255)
        grown.append(extra[mixed])
        grown_configs.append(extra_configs[mixed])
        nxt = np.unique(_mixed_face_neighbours(extra[mixed], extra_configs[mixed], n))
        nxt = nxt[~_are_candidates(nxt, n, cand, counts, cap_off)]
        extra = nxt[~np.isin(nxt, added)]
    del cand, configs
    if len(grown) > 1:
        cells, cell_configs = np.concatenate(grown), np.concatenate(grown_configs)
        if reduce is not None:  # slabs are runs of cells in x order
            by_id = np.argsort(cells, kind="stable")
            cells, cell_configs = cells[by_id], cell_configs[by_id]
    del grown, grown_configs
    bases = np.array([0, 2 * len(rays[1]), 2 * (len(rays[1]) + len(rays[3]))], dtype=np.int64)
    n_crossings = 2 * (len(rays[1]) + len(rays[3]) + len(rays[5]))
    workers = max(1, numba.get_num_threads())
    # Runs of cells of about SLAB_FACES triangles (the slabs when streamed, the threads' shares of the emission),
    # each with the rows its triangles take; the cells' own first rows are made per run, not kept for all.
    first = np.zeros(len(cells) + 1, dtype=np.int64)
    np.cumsum(tri_counts.astype(np.uint8)[cell_configs], dtype=np.int64, out=first[1:])
    total = int(first[-1])
    bounds = np.searchsorted(first, np.arange(0, total, SLAB_FACES), side="right") - 1
    runs = [(a, b, int(first[a]), int(first[b])) for a, b in
            itertools.pairwise(np.unique(np.concatenate([bounds, [len(cells)]])))]
    del first, bounds

    def emit(start: int, stop: int, keys: np.ndarray) -> np.ndarray:
        """The keys of cells[start:stop]'s triangles, written into ``keys``."""
        counts = tri_counts[cell_configs[start:stop]]
        _emit(cells[start:stop], cell_configs[start:stop], tri_counts, tri_edges, EDGE_CORNERS, EDGE_AXIS,
              EDGE_ORIGIN, n, lo, h, np.concatenate([[0], np.cumsum(counts)]), *rays, bases, keys)
        return keys

    def place(keys: np.ndarray) -> np.ndarray:
        """Positions of sorted vertex keys (edge midpoints, negative, first)."""
        out = np.empty((len(keys), 3))
        mids = int(np.searchsorted(keys, 0))
        _midpoints(-1 - keys[:mids], n, lo, h, out[:mids])
        _crossing_positions(keys[mids:], n, lo, h, *rays, bases, out[mids:])
        return out

    if reduce is None:
        keys = np.empty((total, 3), dtype=np.int64)
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda run: emit(run[0], run[1], keys[run[2]:run[3]]), runs))
        del cells, cell_configs
        faces, crossing_ids, midpoint_codes = _index_vertices(keys, n_crossings)
        vertices = np.empty((len(crossing_ids) + len(midpoint_codes), 3))
        _crossing_positions(crossing_ids, n, lo, h, *rays, bases, vertices[: len(crossing_ids)])
        _midpoints(midpoint_codes, n, lo, h, vertices[len(crossing_ids):])
        interpolated = len(midpoint_codes)
    else:
        def reduced(start: int, stop: int, row0: int, row1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                          np.ndarray, int]:
            keys, local = _distinct(emit(start, stop, np.empty((row1 - row0, 3), dtype=np.int64)).ravel())
            v, f, origin = reduce(place(keys), local.reshape(-1, 3), (row1 - row0) / total)
            del local
            release_freed_memory()
            return keys, origin, v, f, int(np.searchsorted(keys, 0))

        # Each slab is emitted and reduced on a worker thread (the kernels and the reducer release the GIL), so
        # at most ``workers`` slabs exist at full resolution at a time; the reduced ones are joined in order, the
        # copies that handle cuts made getting ids after the crossings'.
        midpoints = []  # per slab; a border midpoint counts once per slab

        def slabs(pool: ThreadPoolExecutor):
            for keys, origin, v, f, count in pool.map(lambda run: reduced(*run), runs):
                midpoints.append(count)
                yield keys, origin, v, f

        with ThreadPoolExecutor(workers) as pool:
            vertices, faces = join_pieces(slabs(pool), n_crossings)
        del cells, cell_configs
        interpolated = sum(midpoints)
    vertices, faces, cavities = _drop_cavities(vertices, faces)
    return HullSurface(vertices, faces, visited, interpolated, cavities)
