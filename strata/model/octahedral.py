"""Octahedral maps: unit directions ↔ points of a square, for direction look-up tables.

**Sphere** (Praun & Hoppe 2003; Meyer et al. 2010). A unit vector d = (x, y, z) is projected radially onto the
octahedron |x| + |y| + |z| = 1: p = d / (|x| + |y| + |z|). The upper half (z ≥ 0) of the octahedron is the
square's inner diamond |u| + |v| ≤ 1, (u, v) = (p_x, p_y). Each lower face (z < 0) is folded outward over its
edge of the diamond into the corner triangle of the same quadrant:

    (u, v) = ((1 − |p_y|) sgn p_x, (1 − |p_x|) sgn p_y),

so the whole of [−1, 1]² is used. The inverse is z = 1 − |u| − |v|, and where z < 0,
(x, y) = ((1 − |v|) sgn u, (1 − |u|) sgn v); then normalize. The square's border wraps: (1, v) and (1, −v)
are the same direction (likewise on the other three edges), and all four corners are the south pole.

**Hemisphere** (z ≥ 0, e.g. lights, which are on the camera's side). The diamond |p_x| + |p_y| ≤ 1 of the
upper half is rotated by 45° and scaled by √2 onto the whole square: (u, v) = (p_x + p_y, p_x − p_y), with
inverse p = ((u + v)/2, (u − v)/2), z = 1 − |p_x| − |p_y|. The square's border is the horizon z = 0; a
direction below the horizon is mapped to the horizon point above it.

Both maps are piecewise linear from the square onto the octahedron, which is flat on each face, so a
triangle of the square inside one face maps to a geodesic triangle of the sphere. Texture coordinates
t = (uv + 1)/2 ∈ [0, 1]²; an R×R table has texel (i, j) (i along u, j along v) centred at t = ((i, j) + 0.5)/R.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

Domain = Literal["sphere", "hemisphere"]
DOMAINS: tuple[Domain, ...] = ("sphere", "hemisphere")


def _sign(a: np.ndarray) -> np.ndarray:
    """sgn with sgn 0 = +1, so the fold is defined on the axes."""
    return np.where(a >= 0.0, 1.0, -1.0)


def sphere_encode(dirs: np.ndarray) -> np.ndarray:
    """Directions (..., 3) (any length > 0) → square points (..., 2) in [−1, 1]²."""
    d = np.asarray(dirs, dtype=np.float64)
    p = d / np.abs(d).sum(axis=-1, keepdims=True)
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    lower = pz < 0.0
    u = np.where(lower, (1.0 - np.abs(py)) * _sign(px), px)
    v = np.where(lower, (1.0 - np.abs(px)) * _sign(py), py)
    return np.stack([u, v], axis=-1)


def sphere_decode(uv: np.ndarray) -> np.ndarray:
    """Square points (..., 2) in [−1, 1]² → unit directions (..., 3)."""
    uv = np.asarray(uv, dtype=np.float64)
    u, v = uv[..., 0], uv[..., 1]
    z = 1.0 - np.abs(u) - np.abs(v)
    lower = z < 0.0
    x = np.where(lower, (1.0 - np.abs(v)) * _sign(u), u)
    y = np.where(lower, (1.0 - np.abs(u)) * _sign(v), v)
    d = np.stack([x, y, z], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def hemisphere_encode(dirs: np.ndarray) -> np.ndarray:
    """Directions (..., 3) (any length > 0; z < 0 is taken as the horizon) → square points (..., 2) in [−1, 1]²."""
    d = np.asarray(dirs, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], np.maximum(d[..., 2], 0.0)
    s = np.abs(x) + np.abs(y) + z
    px, py = x / s, y / s
    return np.stack([px + py, px - py], axis=-1)


def hemisphere_decode(uv: np.ndarray) -> np.ndarray:
    """Square points (..., 2) in [−1, 1]² → unit directions (..., 3) with z ≥ 0."""
    uv = np.asarray(uv, dtype=np.float64)
    px = 0.5 * (uv[..., 0] + uv[..., 1])
    py = 0.5 * (uv[..., 0] - uv[..., 1])
    d = np.stack([px, py, 1.0 - np.abs(px) - np.abs(py)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def encode(dirs: np.ndarray, domain: Domain) -> np.ndarray:
    """Directions (..., 3) → square points (..., 2) in [−1, 1]² of the ``domain``'s map."""
    return sphere_encode(dirs) if domain == "sphere" else hemisphere_encode(dirs)


def decode(uv: np.ndarray, domain: Domain) -> np.ndarray:
    """Square points (..., 2) in [−1, 1]² → unit directions (..., 3) of the ``domain``'s map."""
    return sphere_decode(uv) if domain == "sphere" else hemisphere_decode(uv)


def texel_centres(resolution: int) -> np.ndarray:
    """Square points (R, R, 2) of the texel centres, indexed [i, j] with i along u and j along v."""
    c = (np.arange(resolution) + 0.5) / resolution * 2.0 - 1.0
    return np.stack(np.meshgrid(c, c, indexing="ij"), axis=-1)


def texel_directions(resolution: int, domain: Domain) -> np.ndarray:
    """Unit directions (R, R, 3) at the texel centres of an R×R table over the ``domain``."""
    return decode(texel_centres(resolution), domain)


def _triangle_solid_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Solid angle of the geodesic triangles of unit vertices a, b, c (Van Oosterom & Strackee 1983)."""
    num = np.abs(np.einsum("...i,...i->...", a, np.cross(b, c)))
    den = 1.0 + np.einsum("...i,...i->...", a, b) + np.einsum("...i,...i->...", b, c) \
        + np.einsum("...i,...i->...", c, a)
    return 2.0 * np.arctan2(num, den)


def texel_solid_angles(resolution: int, domain: Domain) -> np.ndarray:
    """Solid angle (R, R) each texel of an R×R table covers; they sum to 4π (sphere) or 2π (hemisphere).

    Exact: each texel is cut into 2×2 sub-squares and each sub-square into the 4 triangles fanning from its
    centre. With an even number 2R of sub-squares per side the map's creases (the axes and the diagonals
    |u| ± |v| = 1 of the sphere map; the diagonals u = ±v of the hemisphere map) run along sub-square edges or
    through sub-square centres along these triangles' edges, so every triangle lies in one face of the
    octahedron and maps to a geodesic triangle.
    """
    n = 2 * resolution
    g = np.linspace(-1.0, 1.0, n + 1)
    corners = decode(np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1), domain)
    c = (g[:-1] + g[1:]) / 2.0
    centres = decode(np.stack(np.meshgrid(c, c, indexing="ij"), axis=-1), domain)
    c00, c10, c11, c01 = corners[:-1, :-1], corners[1:, :-1], corners[1:, 1:], corners[:-1, 1:]
    omega = sum(_triangle_solid_angles(centres, p, q) for p, q in ((c00, c10), (c10, c11), (c11, c01), (c01, c00)))
    return omega.reshape(resolution, 2, resolution, 2).sum(axis=(1, 3))
