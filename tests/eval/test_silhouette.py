"""Silhouette IoU: a sphere mesh against the exact silhouettes of the sphere."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.camera import Camera, intrinsics, look_at
from strata.eval.silhouette import mask_iou, reprojection_iou


def sphere_disc(camera: Camera, centre: np.ndarray, radius: float) -> np.ndarray:
    """Exact silhouette of a sphere: pixels whose ray makes an angle ≤ asin(r / |S - C|) with the centre ray."""
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    origin, rays = camera.pixel_to_ray(np.column_stack([u.ravel(), v.ravel()]))
    to_centre = centre - origin
    distance = np.linalg.norm(to_centre)
    cos_angle = rays @ to_centre / distance
    return (cos_angle >= np.sqrt(1 - (radius / distance) ** 2)).reshape(camera.height, camera.width)


def test_mask_iou():
    a = np.zeros((4, 5), dtype=bool)
    b = np.zeros((4, 5), dtype=bool)
    assert mask_iou(a, b) == 1.0
    a[:2] = True
    b[1:3] = True
    assert mask_iou(a, b) == pytest.approx(1 / 3)
    assert mask_iou(a, a) == 1.0 and mask_iou(a, ~a) == 0.0
    with pytest.raises(ValueError, match="shapes"):
        mask_iou(a, a.T)


def test_sphere_mesh_reproduces_its_silhouettes():
    centre, radius = np.array([0.2, -0.1, 0.3]), 0.8
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    rng = np.random.default_rng(7)
    cameras, masks = [], []
    for k in range(9):  # enough views for the progress bar
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        eye = centre + rng.uniform(2.5, 4.0) * direction
        target = centre + rng.uniform(-0.3, 0.3, 3)  # off-centre: the silhouette is an ellipse
        camera = look_at(eye, target, rng.normal(size=3), intrinsics(150.0, 120, 100), 120, 100, f"view{k}")
        cameras.append(camera)
        masks.append(sphere_disc(camera, centre, radius))
    ious = reprojection_iou(sphere.vertices + centre, sphere.faces, cameras, masks)
    assert ious.shape == (9,) and ious.min() >= 0.99
    shifted = reprojection_iou(sphere.vertices + centre + [0.3, 0, 0], sphere.faces, cameras[:2], masks[:2])
    assert shifted.max() < 0.9
    with pytest.raises(ValueError, match="masks"):
        reprojection_iou(sphere.vertices, sphere.faces, cameras, masks[:3])
    with pytest.raises(ValueError, match="mask shape"):
        reprojection_iou(sphere.vertices, sphere.faces, cameras[:1], [masks[0].T])
