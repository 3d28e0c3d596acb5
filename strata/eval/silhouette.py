"""Silhouette agreement: the figure of merit for a visual hull.

For view v with object mask M_v (the input silhouette) and the mesh's rasterized silhouette S_v (pixels whose
centre some triangle covers, :func:`strata.core.rasterize.rasterize`), the reprojection IoU is
|S_v ∩ M_v| / |S_v ∪ M_v| ∈ [0, 1]. The exact visual hull of consistent masks reproduces each of them
(IoU 1), so values below 1 measure discretization error, or point at views whose mask or camera disagrees
with the others.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from strata.core.camera import Camera
from strata.core.rasterize import rasterize

# Show a progress bar from this many views on.
PROGRESS_MIN_VIEWS = 8


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of the same shape; 1.0 when both are empty."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"mask shapes differ: {a.shape} vs {b.shape}")
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def reprojection_iou(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera],
                     masks: Sequence[np.ndarray]) -> np.ndarray:
    """Per-view IoU (float64, one per camera) between the mesh's silhouette and the boolean H×W ``masks``."""
    if len(cameras) != len(masks):
        raise ValueError(f"{len(cameras)} cameras but {len(masks)} masks")
    ious = np.empty(len(cameras))
    views = tqdm(zip(cameras, masks, strict=True), total=len(cameras), desc="reprojection IoU", unit="view",
                 leave=False, disable=True if len(cameras) < PROGRESS_MIN_VIEWS else None)  # None: only on a terminal
    for k, (camera, mask) in enumerate(views):
        if np.shape(mask) != (camera.height, camera.width):
            raise ValueError(f"view {k} ({camera.name or 'camera'}): mask shape {np.shape(mask)} does not match "
                             f"the camera's {camera.height}×{camera.width}")
        ious[k] = mask_iou(rasterize(vertices, faces, camera).mask, mask)
    return ious
