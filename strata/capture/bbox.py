"""The capture's bounding box, from the cameras and silhouettes alone.

The object lies inside each view's silhouette cone, hence inside the cone over the silhouette's bounding
rectangle [u0, u1] × [v0, v1]. With P = K[R|t] and X̃ = (X, 1), the side u ≥ u0 of that cone is the
half-space (P₀ − u0 P₂)·X̃ ≥ 0 (for points in front, P₂·X̃ > 0), and likewise for the other three sides, so
the intersection over all views is a convex polyhedron; six linear programs give its extent along each
axis. A side where the silhouette touches the image border is dropped: there the object may go on outside
the frame. Padding by a small fraction keeps the surface away from the box.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from strata.core.camera import Camera
from strata.core.errors import InputError


def _half_spaces(camera: Camera, mask: np.ndarray) -> list[np.ndarray]:
    """Rows a of the constraints a·X̃ ≥ 0 for one view."""
    rows_any = np.flatnonzero(mask.any(axis=1))
    cols_any = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    P = camera.P
    out = [P[2]]  # in front of the camera
    u0, u1 = cols_any[0] - 0.5, cols_any[-1] + 0.5
    v0, v1 = rows_any[0] - 0.5, rows_any[-1] + 0.5
    if cols_any[0] > 0:
        out.append(P[0] - u0 * P[2])
    if cols_any[-1] < w - 1:
        out.append(u1 * P[2] - P[0])
    if rows_any[0] > 0:
        out.append(P[1] - v0 * P[2])
    if rows_any[-1] < h - 1:
        out.append(v1 * P[2] - P[1])
    return out


def silhouette_bbox(cameras: list[Camera], masks: list[np.ndarray], padding: float = 0.03,
                    source: str = "masks") -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (lo, hi) around the intersection of the views' silhouette-rectangle cones."""
    rows = []
    for cam, mask in zip(cameras, masks, strict=True):
        for a in _half_spaces(cam, mask):
            rows.append(a / np.linalg.norm(a[:3]))
    A = np.array(rows)
    # a·X + a₃ ≥ 0  ⇔  −a·X ≤ a₃
    A_ub, b_ub = -A[:, :3], A[:, 3]
    lo, hi = np.empty(3), np.empty(3)
    for axis in range(3):
        for sign, store in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(3)
            c[axis] = sign
            res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
            if res.status == 2:
                raise InputError(source, "silhouettes",
                                 "no point lies inside every view's silhouette: the cameras or masks disagree")
            if res.status == 3:
                raise InputError(source, "bounding box", "the views do not enclose the object (the silhouette "
                                 "cones leave it unbounded along " + "xyz"[axis] + "): add views from other "
                                 "directions, or give the box to carve (strata hull --bbox)")
            if res.status != 0:
                raise InputError(source, "bounding box", f"could not be computed ({res.message})")
            store[axis] = res.x[axis]
    pad = padding * (hi - lo).max()
    return lo - pad, hi + pad


def check_bbox_seen(cameras: list[Camera], lo: np.ndarray, hi: np.ndarray, source: str = "--bbox") -> None:
    """Raise unless some camera sees part of the box (its corners' projections overlap the image)."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    for cam in cameras:
        uv, z = cam.project(corners)
        if np.any(z <= 0):
            if np.all(z <= 0):
                continue
            return  # the box straddles this camera's image plane: it sees part of it
        if uv[:, 0].max() >= -0.5 and uv[:, 0].min() < cam.width - 0.5 and uv[:, 1].max() >= -0.5 \
                and uv[:, 1].min() < cam.height - 0.5:
            return
    raise InputError(source, "bounding box", f"no camera sees the box {lo.tolist()} – {hi.tolist()}")
