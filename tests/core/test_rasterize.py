"""Rasterizer: coverage against analytic silhouettes, exact depth, the tie rule, near-plane clipping."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.rasterize import rasterize


def sphere_camera(direction: np.ndarray, distance: float, focal: float, size: int) -> Camera:
    """A look_at camera at ``distance·direction`` aimed at the origin."""
    direction = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return look_at(distance * direction, np.zeros(3), up, intrinsics(focal, size, size), size, size)


def screen_camera(size: int, focal: float = 100.0) -> Camera:
    """Camera at the origin looking down +z (R = I, t = 0)."""
    return Camera(intrinsics(focal, size, size), np.eye(3), np.zeros(3), size, size)


def unproject(camera: Camera, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Camera-space points at depth ``z`` seen at pixels ``uv`` of a camera with R = I, t = 0."""
    homog = np.column_stack([uv, np.ones(len(uv))])
    return np.linalg.solve(camera.K, homog.T).T * np.asarray(z, dtype=np.float64)[:, None]


def coverage_count(vertices: np.ndarray, faces: np.ndarray, camera: Camera) -> np.ndarray:
    """How many triangles cover each pixel centre, rendering every triangle on its own."""
    count = np.zeros((camera.height, camera.width), dtype=np.int64)
    for f in range(len(faces)):
        count += rasterize(vertices, faces[f:f + 1], camera).mask
    return count


def pixel_centres(camera: Camera) -> np.ndarray:
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def test_sphere_silhouette_matches_the_projected_disc():
    r, d, f, size = 1.0, 4.0, 400.0, 301
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    raster = rasterize(sphere.vertices, sphere.faces, sphere_camera([0.3, -1.0, 0.2], d, f, size))
    rho = f * r / np.sqrt(d**2 - r**2)
    # Measured: +0.01 % at subdivision 5 (-0.15 % at 4, where the inscribed polyhedron is visibly smaller).
    assert raster.mask.sum() == pytest.approx(np.pi * rho**2, rel=1e-3)
    assert np.isinf(raster.depth[~raster.mask]).all() and (raster.face[~raster.mask] == -1).all()


def test_depth_at_a_vertex_on_the_optical_axis_is_exact():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    direction = sphere.vertices[17] / np.linalg.norm(sphere.vertices[17])
    camera = sphere_camera(direction, 3.5, 300.0, 101)  # principal point (50, 50) is a pixel centre
    raster = rasterize(sphere.vertices, sphere.faces, camera)
    assert raster.depth[50, 50] == pytest.approx(2.5, abs=1e-4)


def test_depth_and_barycentrics_are_perspective_correct_on_a_cube():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    camera = look_at([2.1, -1.7, 1.4], [0.05, 0.0, -0.1], [0, 0, 1], intrinsics(250.0, 201, 181), 201, 181)
    raster = rasterize(box.vertices, box.faces, camera)

    # Ray–box intersection (slab method) along each pixel ray; with R K⁻¹(u, v, 1) as direction, t = depth.
    uv = pixel_centres(camera)
    direction = np.linalg.solve(camera.K, np.column_stack([uv, np.ones(len(uv))]).T).T @ camera.R
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (-0.5 - camera.centre) / direction
        t1 = (0.5 - camera.centre) / direction
    t_in = np.minimum(t0, t1).max(axis=1).reshape(camera.height, camera.width)
    t_out = np.maximum(t0, t1).min(axis=1).reshape(camera.height, camera.width)
    hit = t_in < t_out
    assert 5000 < hit.sum() < camera.width * camera.height
    assert (raster.mask != hit).sum() <= 2  # only pixel centres within 1/256 px of the outline may differ
    both = raster.mask & hit
    np.testing.assert_allclose(raster.depth[both], t_in[both], rtol=0, atol=2e-6)

    # The point interpolated with the barycentrics lies on the pixel ray at the stored depth.
    f = raster.face[both]
    b = raster.bary[both].astype(np.float64)
    tri = box.vertices[box.faces[f]]
    X = (1 - b[:, 0] - b[:, 1])[:, None] * tri[:, 0] + b[:, :1] * tri[:, 1] + b[:, 1:] * tri[:, 2]
    proj, z = camera.project(X)
    v, u = np.nonzero(both)
    np.testing.assert_allclose(proj, np.column_stack([u, v]), atol=1e-3)
    np.testing.assert_allclose(z, raster.depth[both], rtol=1e-5)
    assert (b >= -1e-4).all() and (b.sum(axis=1) <= 1 + 1e-4).all()  # snapping moves edges by ≤ 1/512 px


def test_two_triangles_sharing_an_edge_cover_the_quad_exactly_once():
    camera = screen_camera(64)
    # The diagonal A–C has direction (1, 1) through (8.25, 9.25): it passes through the pixel centres (k, k + 1).
    quad = np.array([[8.25, 9.25], [55.7, 14.1], [52.25, 53.25], [6.3, 47.9]])
    vertices = unproject(camera, quad, [2.0, 3.0, 5.0, 2.5])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    first = rasterize(vertices, faces[:1], camera).mask
    second = rasterize(vertices, faces[1:], camera).mask
    assert not (first & second).any()
    on_diagonal = [(k + 1, k) for k in range(9, 52)]
    assert all(first[p] or second[p] for p in on_diagonal)

    uv = pixel_centres(camera)
    inside = np.ones(len(uv), dtype=bool)
    for a, b in zip(quad, np.roll(quad, -1, axis=0), strict=True):  # the quad winds clockwise on screen
        inside &= (b[0] - a[0]) * (uv[:, 1] - a[1]) - (b[1] - a[1]) * (uv[:, 0] - a[0]) > 0
    np.testing.assert_array_equal(first | second, inside.reshape(64, 64))
    np.testing.assert_array_equal(rasterize(vertices, faces, camera).mask, first | second)


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_a_triangulated_grid_covers_every_pixel_exactly_once(jitter):
    """Vertices on pixel centres (every edge and vertex a tie), then jittered off them."""
    rng = np.random.default_rng(3)
    n, step, origin = 7, 5, 6
    gy, gx = np.mgrid[0:n + 1, 0:n + 1]
    uv = origin + step * np.column_stack([gx.ravel(), gy.ravel()]).astype(np.float64)
    interior = ((gx > 0) & (gx < n) & (gy > 0) & (gy < n)).ravel()
    uv[interior] += rng.uniform(-jitter, jitter, (interior.sum(), 2)) * step
    camera = screen_camera(48)
    vertices = unproject(camera, uv, rng.uniform(1.0, 3.0, len(uv)))
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, i * (n + 1) + j + 1, (i + 1) * (n + 1) + j + 1, (i + 1) * (n + 1) + j
            faces += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    faces = np.array(faces)
    faces[::3] = faces[::3, ::-1]  # mixed windings
    count = coverage_count(vertices, faces, camera)
    lo, hi = origin, origin + n * step
    assert count.max() == 1
    assert (count[lo + 1:hi, lo + 1:hi] == 1).all()
    assert count[:lo].sum() == count[hi + 1:].sum() == count[:, :lo].sum() == count[:, hi + 1:].sum() == 0


def test_a_closed_mesh_covers_each_pixel_once_per_layer():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    direction = sphere.vertices[5] / np.linalg.norm(sphere.vertices[5])
    for camera in (sphere_camera([1.0, 0.4, -0.3], 3.0, 60.0, 71), sphere_camera(direction, 3.0, 60.0, 71)):
        count = coverage_count(sphere.vertices, sphere.faces, camera)
        raster = rasterize(sphere.vertices, sphere.faces, camera)
        assert set(np.unique(count)) == {0, 2}  # front and back layer, silhouette edges included
        np.testing.assert_array_equal(count == 2, raster.mask)
        flipped = rasterize(sphere.vertices, sphere.faces[:, ::-1], camera)
        np.testing.assert_array_equal(flipped.face, raster.face)


def test_nearest_surface_wins_in_either_order():
    camera = screen_camera(40)
    square = np.array([[5.0, 5.0], [30.0, 5.0], [30.0, 30.0], [5.0, 30.0]])
    near = unproject(camera, square, np.full(4, 2.0))
    far = unproject(camera, square + 6.0, np.full(4, 3.0))
    vertices = np.vstack([near, far])
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    for faces in (np.vstack([quad, quad + 4]), np.vstack([quad + 4, quad])):
        raster = rasterize(vertices, faces, camera)
        assert (faces[raster.face[12:30, 12:30]] < 4).all()
        assert raster.depth[20, 20] == pytest.approx(2.0)
        assert raster.depth[33, 33] == pytest.approx(3.0)


@pytest.mark.parametrize("near", [1e-6, 2.0])
def test_a_triangle_passing_behind_the_camera_is_clipped_at_the_near_plane(near):
    """A floor triangle (y = 1, below the camera) with one vertex behind it: only the part ahead is drawn."""
    camera = screen_camera(81, focal=40.0)
    floor = np.array([[-6.0, 1.0, 4.0], [6.0, 1.0, 4.0], [0.0, 1.0, -3.0]])
    raster = rasterize(floor, np.array([[0, 1, 2]]), camera, near=near)

    uv = pixel_centres(camera)
    ray = np.linalg.solve(camera.K, np.column_stack([uv, np.ones(len(uv))]).T).T
    finite = ray[:, 1] > 0
    s = np.full(len(uv), np.inf)
    s[finite] = 1.0 / ray[finite, 1]  # depth where the ray meets the floor
    P = np.where(finite, s, 0.0)[:, None] * ray
    xz = floor[:, [0, 2]]
    margin = np.full(len(uv), np.inf)
    for a, b in zip(xz, np.roll(xz, -1, axis=0), strict=True):
        e = b - a
        margin = np.minimum(margin, -(e[0] * (P[:, 2] - a[1]) - e[1] * (P[:, 0] - a[0])) / np.linalg.norm(e))
    margin[~finite] = -np.inf
    expected = (margin > 0) & (s >= near)
    clear = (np.abs(margin) > 1e-3) & (np.abs(s - near) > 1e-3)
    mask = raster.mask.ravel()
    np.testing.assert_array_equal(mask[clear], expected[clear])
    assert not raster.mask[:41].any()  # nothing at or above the horizon v = 40: no wrap-around
    assert raster.mask[-1].any() == (near < 1.0)
    np.testing.assert_allclose(raster.depth.ravel()[mask], s[mask], rtol=1e-6)


def test_a_triangle_far_beyond_the_guard_band_still_fills_the_image():
    camera = screen_camera(50)
    big = np.array([[-1e4, -1e4, 5.0], [3e4, -1e4, 5.0], [-1e4, 3e4, 5.0]])
    raster = rasterize(big, np.array([[0, 1, 2]]), camera)
    assert raster.mask.all()
    np.testing.assert_allclose(raster.depth, 5.0, rtol=1e-6)
    behind = rasterize(big * [1, 1, -1], np.array([[0, 1, 2]]), camera)
    assert not behind.mask.any()


def test_empty_and_invalid_input():
    camera = screen_camera(8)
    empty = rasterize(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), camera)
    assert empty.depth.shape == (8, 8) and empty.depth.dtype == np.float32 and not empty.mask.any()
    assert empty.face.dtype == np.int32 and empty.bary.shape == (8, 8, 2)
    with pytest.raises(ValueError, match="vertices"):
        rasterize(np.zeros((3, 2)), np.array([[0, 1, 2]]), camera)
    with pytest.raises(ValueError, match="non-finite"):
        rasterize(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, np.nan, 1.0]]), np.array([[0, 1, 2]]), camera)
    with pytest.raises(ValueError, match="faces"):
        rasterize(np.zeros((3, 3)), np.array([[0.0, 1.0, 2.0]]), camera)
    with pytest.raises(ValueError, match="indices"):
        rasterize(np.zeros((3, 3)), np.array([[0, 1, 3]]), camera)
    with pytest.raises(ValueError, match="near"):
        rasterize(np.zeros((3, 3)), np.array([[0, 1, 2]]), camera, near=0.0)
