"""A fixed-camera model's image plane in its capture's world (strata.model.image_plane)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera, intrinsics
from strata.model.image_plane import SURFACE_FROM_CAMERA, image_plane, legacy_image_plane
from strata.model.relightable import image_quad


def _camera(t, K=None, w=40, h=30):
    R = Rotation.from_euler("zyx", [30, -50, 10], degrees=True).as_matrix()
    return Camera(intrinsics(50.0, w, h) if K is None else K, R, np.asarray(t, float), w, h)


@pytest.mark.parametrize("K", [None, np.array([[61.0, 2.0, 12.3], [0.0, 44.0, 20.9], [0.0, 0.0, 1.0]])])
def test_the_capture_camera_sees_the_quad_covering_its_image(K):
    camera = _camera([0.4, -0.3, 2.5], K)
    plane = image_plane(camera)
    assert plane.depth == 2.5 and plane.depth_source == "capture"
    mesh = plane.quad()
    world = mesh.positions.astype(np.float64) @ plane.rotation.T + plane.translation
    uv, depth = camera.project(world)
    np.testing.assert_allclose(uv, [[-0.5, -0.5], [39.5, -0.5], [39.5, 29.5], [-0.5, 29.5]], atol=1e-4)
    np.testing.assert_allclose(depth, 2.5, rtol=1e-6)
    normal = plane.rotation @ mesh.normals[0]
    assert normal @ (camera.centre - world.mean(axis=0)) > 0  # the quad faces its camera
    np.testing.assert_allclose(plane.rotation @ plane.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(plane.rotation) == pytest.approx(1.0)


def test_a_light_means_the_same_surface_direction_from_the_camera_or_the_world():
    plane = image_plane(_camera([0.0, 0.0, 3.0]))
    light = np.array([0.3, -0.4, -0.866])
    world = plane.world_light(light)
    np.testing.assert_allclose(world, plane.camera.R.T @ light)
    np.testing.assert_allclose(plane.rotation.T @ world, SURFACE_FROM_CAMERA @ light, atol=1e-12)


def test_without_a_depth_the_quad_is_one_unit_long_and_legacy_files_keep_their_quad():
    plane = image_plane(_camera([0.0, 0.0, 0.0]))  # the world origin at the camera: depth unknown
    assert plane.depth_source == "default"
    lo, hi = plane.quad().bounds()
    assert max(hi - lo) == pytest.approx(1.0)
    for size in ((30, 40), (50, 20)):
        legacy = legacy_image_plane(size)
        np.testing.assert_allclose(legacy.quad().positions, image_quad(size).positions, atol=1e-7)
        np.testing.assert_allclose(legacy.rotation, SURFACE_FROM_CAMERA)  # world = the inferred camera's frame
