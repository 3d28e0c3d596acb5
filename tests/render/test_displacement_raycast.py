"""The CPU displacement ray caster against analytic surfaces and rasterized fine tessellations (thesis §5.2)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from fixtures.displacement_maps import PLANAR_SCALE, RADIUS, bumps, sphere_map, walls_through_the_camera
from scipy import ndimage

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.rasterize import rasterize
from strata.render.displacement_raycast import raycast_displaced, raycast_planar
from strata.render.displacement_volume import INTERACTIVE, RaycastOptions, prism_tetrahedra, shade
from strata.render.sampling import sample_bilinear


def _rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre and per-pixel directions with camera z 1 per unit (so a point at t has depth t)."""
    ys, xs = np.mgrid[0:camera.height, 0:camera.width]
    pix = np.stack([xs, ys, np.ones_like(xs)], axis=-1).reshape(-1, 3).astype(np.float64)
    d = pix @ np.linalg.inv(camera.K).T @ camera.R
    return camera.centre, d.reshape(camera.height, camera.width, 3)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


# -- planar ------------------------------------------------------------------------------------------------







@pytest.fixture(scope="module")
def planar():
    return planar_scene()


def planar_scene():
    """The bumps on a rectangle at a grazing angle: height, rect transform, camera, ray cast, rasterized relief."""
    height = bumps(128)
    # a 2 × 1.5 rectangle turned 20° about z, seen from a grazing 12° elevation across its long side
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    rect = np.eye(4)
    rect[:3, 0] = 2.0 * np.array([c, s, 0])
    rect[:3, 1] = 1.5 * np.array([-s, c, 0])
    rect[:3, 3] = [-1.0, -0.7, 0.0]
    centre = rect[:3, :3] @ [0.5, 0.5, 0.0] + rect[:3, 3]
    eye = centre + 3.2 * np.array([0.15, -np.cos(np.radians(12)), np.sin(np.radians(12))])
    camera = look_at(eye, centre, [0, 0, 1], intrinsics(300, 240, 160), 240, 160)
    frame = raycast_planar(height, PLANAR_SCALE, rect, camera, n_samples=96)
    # the same bilinear height field, tessellated at 4 vertices per texel (texel centres are grid points)
    g = np.linspace(0.0, 1.0, 4 * height.shape[0] + 1)
    uu, vv = np.meshgrid(g, g)
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(np.float32)
    w = PLANAR_SCALE * sample_bilinear(height[..., None], uv)[:, 0]
    local = np.column_stack([uv, w]).astype(np.float64)
    world = local @ rect[:3, :3].T + rect[:3, 3]
    m = len(g)
    idx = np.arange(m * m).reshape(m, m)
    a, b, cc, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, cc], -1).reshape(-1, 3), np.stack([a, cc, d], -1).reshape(-1, 3)])
    raster = rasterize(world, faces, camera)
    # rasterize draws both windings: a ray entering the box through a side wall below the relief sees the
    # relief's underside there, which the ray caster (rightly, §5.2.1) does not count
    _, dirs = _rays(camera)
    tri = world[faces[np.maximum(raster.face, 0)]]
    normal = np.cross(tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :])
    up = np.cross(rect[:3, 0], rect[:3, 1])
    normal *= np.sign(normal @ up)[..., None]
    front = raster.mask & ((normal * dirs).sum(-1) < 0)
    return height, rect, camera, frame, raster, front


def test_planar_hits_lie_on_the_height_field(planar):
    height, rect, camera, frame, _, _ = planar
    assert frame.mask.sum() > 5000
    origin, dirs = _rays(camera)
    hits = origin + frame.depth[frame.mask][:, None].astype(np.float64) * dirs[frame.mask]
    local = (hits - rect[:3, 3]) @ np.linalg.inv(rect[:3, :3]).T
    d = PLANAR_SCALE * sample_bilinear(height[..., None], local[:, :2].astype(np.float32))[:, 0]
    err = np.abs(local[:, 2] - d)
    assert err.max() < 1e-2 * PLANAR_SCALE and err.mean() < 3e-4 * PLANAR_SCALE
    assert np.abs(local[:, :2] - frame.uv[frame.mask]).max() < 1e-4
    assert (local[:, :2] >= -1e-6).all() and (local[:, :2] <= 1 + 1e-6).all()


def test_planar_silhouette_and_depth_match_the_tessellated_relief(planar):
    _, rect, camera, frame, raster, front = planar
    assert _iou(frame.mask, raster.mask) >= 0.99
    assert front.sum() > 0.9 * raster.mask.sum()
    both = frame.mask & front
    diagonal = np.linalg.norm(rect[:3, :3] @ [1.0, 1.0, 0.0] + [0, 0, PLANAR_SCALE])
    err = np.abs(frame.depth[both] - raster.depth[both]) / diagonal
    assert np.median(err) < 1e-4 and err.mean() < 3e-4 and np.percentile(err, 99) < 1e-3
    # rays through the relief's bounding box that miss the relief (over the valleys, at the grazing far side)
    origin, dirs = _rays(camera)
    inv = np.linalg.inv(rect[:3, :3])
    o, dl = inv @ (origin - rect[:3, 3]), dirs @ inv.T
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (0.0 - o) / dl, (np.array([1.0, 1.0, PLANAR_SCALE]) - o) / dl
    crosses = np.minimum(ta, tb).max(axis=-1) < np.maximum(ta, tb).min(axis=-1)
    misses = crosses & ~raster.mask
    misses &= ~ndimage.binary_dilation(raster.mask, iterations=1)  # not on the silhouette's edge pixels
    assert misses.sum() > 1000
    assert not frame.mask[misses].any()


def test_planar_normals_and_shading(planar):
    _, rect, _, frame, _, _ = planar
    n = frame.normal[frame.mask]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    up = np.cross(rect[:3, 0], rect[:3, 1])
    assert (n @ (up / np.linalg.norm(up)) > 0.2).all()
    picture = shade(frame, np.array([0.3, -0.5, 1.0]), np.array([1.0, 0.5, 0.25]))
    assert picture.shape == (*frame.depth.shape, 3)
    assert (picture[~frame.mask] == 0).all() and picture[frame.mask, 0].std() > 0.05
    assert np.allclose(picture[frame.mask, 1], 0.5 * picture[frame.mask, 0], atol=1e-6)


# -- arbitrary mesh: a sphere of radius RADIUS displaced from the unit icosphere -------------------------





def _sphere_depth(camera: Camera) -> np.ndarray:
    origin, dirs = _rays(camera)
    a = (dirs * dirs).sum(-1)
    b = 2 * dirs @ origin
    c = origin @ origin - RADIUS**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, (-b - np.sqrt(disc)) / (2 * a), np.inf)


@pytest.fixture(scope="module")
def sphere():
    return sphere_scene()


def sphere_scene():
    """The displaced sphere: map, camera, rasterized fine sphere, analytic depth."""
    dmap = sphere_map(2, 256)
    camera = look_at([0.6, -3.2, 1.4], [0, 0, 0], [0, 0, 1], intrinsics(220, 200, 150), 200, 150)
    fine = trimesh.creation.icosphere(5)
    raster = rasterize(np.asarray(fine.vertices) * RADIUS, np.asarray(fine.faces), camera)
    return dmap, camera, raster, _sphere_depth(camera)


def _depth_error(frame, truth) -> np.ndarray:
    both = frame.mask & np.isfinite(truth)
    return np.abs(frame.depth[both] - truth[both]) / RADIUS


def test_sphere_tetrahedral_approximation_matches_the_analytic_sphere(sphere):
    dmap, camera, raster, truth = sphere
    frame = raycast_displaced(dmap, camera, options=RaycastOptions(samples=48))
    assert _iou(frame.mask, raster.mask) >= 0.99
    assert _iou(frame.mask, np.isfinite(truth)) >= 0.99
    err = _depth_error(frame, truth)
    assert np.median(err) < 5e-4 and err.mean() < 1e-3 and np.percentile(err, 99) < 1e-2
    assert (frame.face[frame.mask] >= 0).all() and (frame.face[~frame.mask] == -1).all()
    # the normal map at the hit is the sphere's normal there
    origin, dirs = _rays(camera)
    hit = origin + frame.depth[frame.mask][:, None] * dirs[frame.mask]
    cos = (frame.normal[frame.mask] * hit).sum(-1) / np.linalg.norm(hit, axis=1)
    assert np.median(cos) > 0.999


def test_sphere_exact_mode_solves_the_true_surface(sphere):
    dmap, camera, raster, truth = sphere
    frame = raycast_displaced(dmap, camera, options=RaycastOptions(exact=True, exact_samples=64))
    assert _iou(frame.mask, raster.mask) >= 0.99
    err = _depth_error(frame, truth)
    # what remains is the bilinear interpolation of d between texels (and the gutters at chart borders)
    assert np.median(err) < 2e-4 and np.percentile(err, 99) < 3e-3
    tetra = raycast_displaced(dmap, camera, options=RaycastOptions(samples=48))
    assert np.median(_depth_error(frame, truth)) < np.median(_depth_error(tetra, truth))


def test_tight_volumes_give_the_same_hits_with_fewer_samples(sphere):
    dmap, camera, _, truth = sphere
    full = raycast_displaced(dmap, camera, options=RaycastOptions(exact=True, exact_samples=64))
    tight = raycast_displaced(dmap, camera, options=RaycastOptions(exact=True, exact_samples=64, tight=True))
    assert (full.mask == tight.mask).all()
    assert np.abs(full.depth[full.mask] - tight.depth[full.mask]).max() < 1e-5 * RADIUS
    assert tight.stats["pixels"] < full.stats["pixels"]
    # the thesis's algorithm: tight volumes also make the tetrahedral approximation more accurate (§5.4.2)
    full_t = raycast_displaced(dmap, camera, options=RaycastOptions(samples=24))
    tight_t = raycast_displaced(dmap, camera, options=RaycastOptions(samples=24, tight=True))
    assert _iou(full_t.mask, tight_t.mask) > 0.995
    assert tight_t.stats["samples"] < 0.9 * full_t.stats["samples"]
    assert tight_t.stats["pixels"] < 0.7 * full_t.stats["pixels"]
    assert np.mean(_depth_error(tight_t, truth)) < np.mean(_depth_error(full_t, truth))


def test_variable_sampling_rate(sphere):
    dmap, camera, raster, truth = sphere
    frame = raycast_displaced(dmap, camera, options=RaycastOptions(variable=True, samples_per_texel=1.0,
                                                                   tight=True))
    fixed = raycast_displaced(dmap, camera, options=RaycastOptions(samples=48, tight=True))
    assert _iou(frame.mask, raster.mask) >= 0.99
    assert np.median(_depth_error(frame, truth)) < 5e-4
    assert frame.stats["samples"] < fixed.stats["samples"]


def test_object_transform_moves_the_surface(sphere):
    dmap, camera, _, _ = sphere
    shift = np.eye(4)
    shift[:3, :3] = trimesh.transformations.rotation_matrix(0.7, [0, 0, 1])[:3, :3]
    shift[:3, 3] = [0.0, 1.5, 0.0]  # away from the camera along its view direction, roughly
    frame = raycast_displaced(dmap, camera, transform=shift, options=RaycastOptions(samples=48))
    origin, dirs = _rays(camera)
    hit = origin + frame.depth[frame.mask][:, None] * dirs[frame.mask]
    radius = np.linalg.norm(hit - shift[:3, 3], axis=1)
    assert frame.mask.sum() > 1000
    assert np.median(np.abs(radius - RADIUS)) < 2e-3 * RADIUS


# -- the split ---------------------------------------------------------------------------------------------


def test_neighbouring_prisms_split_shared_quads_the_same_way():
    ico = trimesh.creation.icosphere(2)
    faces = np.asarray(ico.faces)
    tets = prism_tetrahedra(faces)
    # each tetrahedron has volume 1/6 in a canonical prism (b₁, b₂, h) ∈ triangle × [0, 1]: they tile it
    corner = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (0.0, 1.0)}
    for f in (0, 17, 101):
        order = {v: corner[k] for k, v in enumerate(np.sort(faces[f]))}
        vols = [abs(np.linalg.det(np.array([[*order[v], lev] for v, lev in t])[1:] -
                                  np.array([*order[t[0][0]], t[0][1]]))) / 6 for t in tets[f].tolist()]
        assert np.allclose(vols, 1 / 6)
    quads: dict[tuple[int, int], list[frozenset]] = {}
    for f in range(len(faces)):
        for i in range(3):
            a, b = sorted((int(faces[f, i]), int(faces[f, (i + 1) % 3])))
            wall = {(a, 0), (a, 1), (b, 0), (b, 1)}
            tris = set()
            for t in tets[f]:
                verts = [tuple(v) for v in t.tolist()]
                for skip in range(4):
                    tri = frozenset(verts[:skip] + verts[skip + 1:])
                    if tri <= wall:
                        tris.add(tri)
            assert len(tris) == 2  # the wall is covered by two tetrahedron faces …
            diagonal = frozenset.intersection(*tris)
            assert diagonal == {(a, 0), (b, 1)}  # … cut along L_a–U_b, a < b
            quads.setdefault((a, b), []).append(frozenset(tris))
    assert all(len(v) == 2 and v[0] == v[1] for v in quads.values())


def test_a_ray_lying_in_a_face_two_tetrahedra_share_is_not_missed():
    """Rounding put such a ray outside both tetrahedra (29 pixels missed here): a tetrahedron the ray misses is
    tried again grown by 10⁻¹² of its barycentrics' scale, so the face belongs to both."""
    dmap, camera = walls_through_the_camera()
    assert raycast_displaced(dmap, camera, options=INTERACTIVE).mask.all()
