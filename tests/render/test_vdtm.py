"""View-dependent texture mapping: exact on training views, ULR blends between them, fallbacks, shared raster."""

from __future__ import annotations

import numpy as np
import pytest

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.mesh import quad, uv_sphere
from strata.core.rasterize import rasterize
from strata.model.view_textures import ViewTextures
from strata.render.sampling import sample_bilinear
from strata.render.scene import Material, Scene, SceneObject
from strata.render.software import render
from strata.render.vdtm import render_vdtm, vdtm_nbytes

TEX = 32
WIDTH, HEIGHT = 64, 48


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def _camera(direction, distance: float, radius: float = 1.0, target=(0.0, 0.0, 0.0)) -> Camera:
    """A camera at ``distance`` along ``direction`` from ``target``, framing a sphere of ``radius``."""
    d = _unit(direction)
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    focal = 0.45 * HEIGHT * distance / radius
    target = np.asarray(target, np.float64)
    return look_at(target + distance * d, target, up, intrinsics(focal, WIDTH, HEIGHT), WIDTH, HEIGHT)


def _surface(mesh, camera: Camera, transform: np.ndarray | None = None):
    """Per covered pixel (flat indices): uv and model-frame point, straight from the raster."""
    obj = SceneObject(mesh, np.eye(4) if transform is None else transform)
    r = rasterize(obj.world_positions(), mesh.faces, camera)
    px = np.flatnonzero(r.mask.reshape(-1))
    b12 = r.bary.reshape(-1, 2)[px].astype(np.float64)
    bary = np.column_stack([1 - b12.sum(1), b12])
    corners = mesh.faces[r.face.reshape(-1)[px]]
    uv = np.einsum("ni,nij->nj", bary, mesh.uvs[corners].astype(np.float64))
    points = np.einsum("ni,nij->nj", bary, mesh.positions[corners].astype(np.float64))
    return px, uv, points, obj.to_model_point(camera.centre)


def _fully_seen(weights: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Whether every texel in the bilinear footprint at uv (with a non-zero coefficient) has weight > 0."""
    seen = (weights > 0).astype(np.float32)[..., None]
    return sample_bilinear(seen, uv.astype(np.float32))[:, 0] > 1 - 1e-6


def _unseen(weights: np.ndarray, uv: np.ndarray) -> np.ndarray:
    seen = (weights > 0).astype(np.float32)[..., None]
    return sample_bilinear(seen, uv.astype(np.float32))[:, 0] == 0


def _ulr(theta: np.ndarray, threshold: float) -> np.ndarray:
    return (1 - theta / threshold) / theta


def _angle(a, b) -> float:
    return float(np.arccos(np.clip(np.dot(_unit(a), _unit(b)), -1, 1)))


@pytest.fixture(scope="module")
def patterned():
    """Six views around a sphere: random textures, one confidence per view, each view blind to a block."""
    rng = np.random.default_rng(3)
    m = 6
    directions = np.array([_unit(v) for v in rng.normal(size=(m, 3))])
    textures = rng.uniform(0.05, 1.0, size=(m, TEX, TEX, 3)).astype(np.float32)
    weights = np.empty((m, TEX, TEX), np.float32)
    for i in range(m):
        weights[i] = rng.uniform(0.3, 1.0)
        y, x = rng.integers(0, TEX - 10, size=2)
        weights[i, y:y + 10, x:x + 10] = 0
    textures[weights == 0] = 0
    return uv_sphere(1.0, 12, 24), ViewTextures(textures, weights, directions)


@pytest.mark.parametrize("distance", [1e6, 1e9])
@pytest.mark.parametrize("j", [0, 3, 5])
def test_camera_on_a_training_view_reproduces_its_texture(patterned, j, distance):
    mesh, views = patterned
    camera = _camera(views.directions[j], distance)
    frame = render_vdtm(mesh, views, camera)
    px, uv, _, _ = _surface(mesh, camera)
    good = _fully_seen(views.weights[j], uv)
    assert good.sum() > 300
    expected = sample_bilinear(views.textures[j], uv[good].astype(np.float32))
    np.testing.assert_allclose(frame.colour.reshape(-1, 3)[px[good]], expected, atol=1e-5)


def _two_views(theta_between: float, confidence=(0.5, 1.0), colours=((1, 0, 0), (0, 1, 0))) -> ViewTextures:
    half = theta_between / 2
    directions = np.array([[np.sin(-half), 0, np.cos(-half)], [np.sin(half), 0, np.cos(half)]])
    textures = np.empty((2, TEX, TEX, 3), np.float32)
    weights = np.empty((2, TEX, TEX), np.float32)
    for i in range(2):
        textures[i] = colours[i]
        weights[i] = confidence[i]
    return ViewTextures(textures, weights, directions)


def test_between_two_views_the_blend_is_convex_and_follows_the_nearer():
    views = _two_views(1.0)
    mesh = quad(1.0, 1.0)
    reds = []
    for phi in np.linspace(-0.45, 0.45, 7):
        camera = _camera((np.sin(phi), 0, np.cos(phi)), 1e6, radius=0.8)
        frame = render_vdtm(mesh, views, camera)
        colour = frame.colour[frame.mask]
        assert len(colour) > 500
        np.testing.assert_allclose(colour.sum(axis=1), 1.0, atol=1e-6)  # on the segment red–green
        assert (colour >= -1e-7).all()
        np.testing.assert_allclose(colour[:, 2], 0.0, atol=1e-7)
        # fewer than k + 1 valid views: θ_t = π; the confidences 0.5 and 1 scale the ULR weights
        wa, wb = 0.5 * _ulr(phi + 0.5, np.pi), 1.0 * _ulr(0.5 - phi, np.pi)
        np.testing.assert_allclose(colour[:, 0], wa / (wa + wb), atol=1e-5)
        reds.append(colour[:, 0].mean())
    assert np.all(np.diff(reds) < 0)  # moving from view a (red, at −x) toward view b (green)


def test_the_k_plus_first_view_sets_the_threshold():
    colours = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    angles = np.array([0.2, -0.3, 0.9])  # nearest to the camera first
    directions = np.stack([np.sin(angles), np.zeros(3), np.cos(angles)], axis=1)
    textures = np.broadcast_to(colours[:, None, None], (3, TEX, TEX, 3)).copy()
    views = ViewTextures(textures, np.ones((3, TEX, TEX), np.float32), directions)
    mesh = quad(1.0, 1.0)
    camera = _camera((0, 0, 1), 1e6, radius=0.8)
    theta = np.abs(angles)
    for k, expected in [(1, [1, 0, 0]), (2, None), (3, None)]:
        frame = render_vdtm(mesh, views, camera, neighbours=k)
        if expected is None:
            threshold = theta[k] if k < 3 else np.pi
            w = _ulr(theta[:k], threshold)
            expected = (w[:, None] * colours[:k]).sum(0) / w.sum()
        np.testing.assert_allclose(frame.colour[frame.mask], np.broadcast_to(expected, (frame.mask.sum(), 3)),
                                   atol=1e-5)


def test_unseen_texels_use_the_next_valid_views_then_the_flat_texture():
    colours = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    angles = np.array([0.0, 0.4, -0.7])
    directions = np.stack([np.sin(angles), np.zeros(3), np.cos(angles)], axis=1)
    textures = np.broadcast_to(colours[:, None, None], (3, TEX, TEX, 3)).copy()
    weights = np.ones((3, TEX, TEX), np.float32)
    weights[0, :, : TEX // 2] = 0  # the nearest view is blind to the left half
    weights[1:, : TEX // 4, : TEX // 4] = 0  # nobody sees the top-left corner
    textures[weights == 0] = 0
    views = ViewTextures(textures, weights, directions)
    mesh = quad(1.0, 1.0)
    camera = _camera((0, 0, 1), 1e6, radius=0.75)  # the quad fills part of the image
    px, uv, _, _ = _surface(mesh, camera)
    near_ok = _fully_seen(weights[0], uv)
    near_blind = _unseen(weights[0], uv)
    nobody = _unseen(weights.max(axis=0), uv)
    others = near_blind & _fully_seen(weights[1], uv) & _fully_seen(weights[2], uv)
    assert near_ok.sum() > 100 and others.sum() > 100 and nobody.sum() > 20

    frame = render_vdtm(mesh, views, camera, neighbours=1, background=(0.1, 0.2, 0.3))
    flat = frame.colour.reshape(-1, 3)
    np.testing.assert_allclose(flat[px[near_ok]], np.broadcast_to(colours[0], (near_ok.sum(), 3)), atol=1e-6)
    np.testing.assert_allclose(flat[px[others]], np.broadcast_to(colours[1], (others.sum(), 3)), atol=1e-6)
    np.testing.assert_allclose(frame.colour[~frame.mask], np.broadcast_to([0.1, 0.2, 0.3], ((~frame.mask).sum(), 3)))

    frame = render_vdtm(mesh, views, camera)  # k = 3, two valid views: θ_t = π
    w = _ulr(np.array([0.4, 0.7]), np.pi)
    expected = (w[:, None] * colours[1:]).sum(0) / w.sum()
    np.testing.assert_allclose(frame.colour.reshape(-1, 3)[px[others]], np.broadcast_to(expected, (others.sum(), 3)),
                               atol=1e-5)
    mean, _ = views.flat()
    np.testing.assert_allclose(frame.colour.reshape(-1, 3)[px[nobody]],
                               sample_bilinear(mean, uv[nobody].astype(np.float32)), atol=1e-6)

    fill = np.random.default_rng(0).uniform(size=(16, 16, 3)).astype(np.float32)
    frame = render_vdtm(mesh, views, camera, fallback=fill)
    got = frame.colour.reshape(-1, 3)
    np.testing.assert_allclose(got[px[nobody]], sample_bilinear(fill, uv[nobody].astype(np.float32)), atol=1e-6)
    np.testing.assert_allclose(got[px[others]], np.broadcast_to(expected, (others.sum(), 3)), atol=1e-5)


def _similarity(scale: float, angle: float, translation) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    transform = np.eye(4)
    transform[:3, :3] = scale * rotation
    transform[:3, 3] = translation
    return transform


def test_mask_and_depth_match_the_reference_renderer(patterned):
    mesh, views = patterned
    transform = _similarity(1.5, 0.7, (0.3, -0.2, 0.5))
    camera = _camera((0.3, 0.5, 1.0), 4.0, radius=1.5, target=(0.3, -0.2, 0.5))
    frame = render_vdtm(mesh, views, camera, transform)
    reference = render(Scene((SceneObject(mesh, transform, Material()),)), camera)
    assert 0.2 < frame.mask.mean() < 0.9
    np.testing.assert_array_equal(frame.mask, reference.mask)
    np.testing.assert_array_equal(frame.depth, reference.depth)
    assert frame.colour.dtype == np.float32 and frame.colour.shape == (HEIGHT, WIDTH, 3)


def test_moving_object_and_camera_together_changes_nothing_but_depth_scale(patterned):
    mesh, views = patterned
    camera = _camera((0.3, 0.5, 1.0), 3.0)
    transform = _similarity(2.0, 0.9, (1.0, 2.0, -1.0))
    rotation, scale, shift = transform[:3, :3] / 2.0, 2.0, transform[:3, 3]
    # R' (s Q x + t') + t'' = s (R x + t) for R' = R Qᵀ, t'' = s t − R' t': the same picture, depth times s
    r_moved = camera.R @ rotation.T
    moved = Camera(camera.K, r_moved, scale * camera.t - r_moved @ shift, WIDTH, HEIGHT)
    a = render_vdtm(mesh, views, camera)
    b = render_vdtm(mesh, views, moved, transform)
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_allclose(b.colour, a.colour, atol=1e-5)
    np.testing.assert_allclose(b.depth[b.mask], scale * a.depth[a.mask], rtol=1e-5)


def _reference_pixel(views: ViewTextures, uv, point, centre, k: int) -> np.ndarray | None:
    """The documented blend, one pixel at a time in plain numpy (None where no view is valid)."""
    m, h, w = views.weights.shape
    x = np.clip(uv[0] * w - 0.5, 0, w - 1)
    y = np.clip(uv[1] * h - 0.5, 0, h - 1)
    x0, y0 = min(int(x), w - 2), min(int(y), h - 2)
    fx, fy = x - x0, y - y0
    taps = [(y0, x0, (1 - fx) * (1 - fy)), (y0, x0 + 1, fx * (1 - fy)), (y0 + 1, x0, (1 - fx) * fy),
            (y0 + 1, x0 + 1, fx * fy)]
    conf = np.array([sum(c * views.weights[i, r, q] for r, q, c in taps) for i in range(m)])
    premult = np.array([sum(c * views.weights[i, r, q] * views.textures[i, r, q] for r, q, c in taps)
                        for i in range(m)])
    d = _unit(centre - point)
    theta = np.arccos(np.clip(views.directions @ d, -1, 1))
    valid = np.flatnonzero(conf > 0)
    if len(valid) == 0:
        return None
    order = valid[np.argsort(theta[valid], kind="stable")]
    threshold = theta[order[k]] if len(order) > k else np.pi
    chosen = order[:k]
    ulr = np.maximum(1 - theta[chosen] / threshold, 0) / theta[chosen]
    return (ulr[:, None] * premult[chosen]).sum(0) / (ulr * conf[chosen]).sum()


def test_matches_a_plain_numpy_evaluation_of_the_formula(patterned):
    mesh, views = patterned
    transform = _similarity(0.8, -0.4, (0.1, 0.0, 0.2))
    camera = _camera((-0.4, 0.2, 1.0), 2.5, radius=0.8, target=(0.1, 0.0, 0.2))  # near: per-pixel directions
    frame = render_vdtm(mesh, views, camera, transform)
    px, uv, points, centre = _surface(mesh, camera, transform)
    got = frame.colour.reshape(-1, 3)
    rng = np.random.default_rng(1)
    checked = 0
    for n in rng.choice(len(px), size=min(400, len(px)), replace=False):
        expected = _reference_pixel(views, uv[n], points[n], centre, 3)
        if expected is None:
            continue
        np.testing.assert_allclose(got[px[n]], expected, atol=2e-5)
        checked += 1
    assert checked > 300


def test_nbytes_is_rgba8_per_view():
    views = _two_views(0.5)
    assert vdtm_nbytes(views) == 2 * TEX * TEX * 4
