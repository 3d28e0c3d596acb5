"""A relief over a fixed-camera model's quad: the meso tier of a three-tier model from a height field (§6.2).

The quad (:mod:`strata.model.image_plane`) lies in the surface frame's plane z = 0 with its normal +z, so a
height field h (H×W, model units, texel (i, j) at the texture's pixel (i, j)) is a displacement map over it
directly: the surface is S(u, v) = P(u, v) + h(u, v) e_z. Its unit normals follow from the height's slopes,
with the texel pitch Δx = (quad width) / W, Δy = (quad height) / H and the rows running down the image (−y):

    n ∝ (−∂h/∂x, −∂h/∂y, 1) = (−(h[i, j+1] − h[i, j−1]) / 2Δx, (h[i+1, j] − h[i−1, j]) / 2Δy, 1)

(central differences, one-sided at the border). Each of the quad's two triangles gets the height's range over
the whole map as its (min, max): a tight, always valid bound for the ray caster.
"""

from __future__ import annotations

import numpy as np

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import DisplacementMap


def height_normals(height: np.ndarray, pitch: tuple[float, float]) -> np.ndarray:
    """Unit surface-frame normals (H, W, 3) float32 of a height field with texel pitch (Δx, Δy)."""
    h = np.asarray(height, np.float64)
    dy_rows, dx = np.gradient(h, pitch[1], pitch[0])  # d/d(row), d/d(column), in model units
    n = np.dstack([-dx, dy_rows, np.ones_like(h)])  # rows run toward −y: ∂h/∂y = −∂h/∂row
    return (n / np.linalg.norm(n, axis=2, keepdims=True)).astype(np.float32)


def relief_displacement(quad: TriangleMesh, height: np.ndarray, normals: np.ndarray | None = None
                        ) -> DisplacementMap:
    """The displacement map of ``height`` (H, W; model units along +z) over a fixed-camera model's ``quad``;
    ``normals`` (H, W, 3, surface frame) default to the height's own (:func:`height_normals`)."""
    height = np.asarray(height, np.float32)
    if height.ndim != 2 or min(height.shape) < 2:
        raise InputError("relief", "height", f"expected an H×W height field (H, W ≥ 2), got shape {height.shape}")
    if not np.isfinite(height).all():
        raise InputError("relief", "height", f"{int((~np.isfinite(height)).sum())} texel(s) are not finite")
    if quad.normals is None or quad.uvs is None or not np.allclose(quad.normals, [0, 0, 1]) \
            or np.abs(quad.positions[:, 2]).max() > 0:
        raise InputError("relief", "quad", "the base must be a fixed-camera model's quad (z = 0, normal +z, UVs)")
    lo, hi = quad.bounds()
    pitch = ((hi[0] - lo[0]) / height.shape[1], (hi[1] - lo[1]) / height.shape[0])
    if normals is None:
        normals = height_normals(height, pitch)
    normals = np.asarray(normals, np.float32)
    if normals.shape != (*height.shape, 3):
        raise InputError("relief", "normals", f"expected shape {(*height.shape, 3)}, got {normals.shape}")
    face_range = np.tile(np.float32([height.min(), height.max()]), (len(quad.faces), 1))
    return DisplacementMap(quad, height, normals, face_range, 1.0, 0.0, float(np.abs(height).max()))
