"""Photo-consistency refinement: a hull that is too large moves onto the textured surface the photos show, and
stays where the photos say nothing."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.mesh import TriangleMesh, uv_sphere
from strata.model.photo_consistency import RefineConfig, refine_by_photo_consistency
from strata.render.scene import Material, Scene, SceneObject
from strata.render.software import render

VIEWS = 14


def _photos(texture: np.ndarray) -> tuple[list, list[np.ndarray]]:
    """A unit sphere wearing ``texture``, from two rings of views."""
    sphere = uv_sphere(1.0, 48, 96)
    cameras = [look_at(4.0 * np.array([np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)]), [0, 0, 0],
                       [0, 0, 1], intrinsics(260, 200, 200), 200, 200, f"v{k}.png")
               for k, (a, e) in enumerate(zip(np.linspace(0, 2 * np.pi, VIEWS, endpoint=False),
                                              np.where(np.arange(VIEWS) % 2, 0.5, -0.2), strict=True))]
    scene = Scene((SceneObject(sphere, material=Material((1, 1, 1), texture, ambient=1, diffuse=0)),))
    return cameras, [linear_to_srgb8(render(scene, c).colour) for c in cameras]


def _bloated(scale: float) -> TriangleMesh:
    ico = trimesh.creation.icosphere(subdivisions=4)
    return TriangleMesh((scale * ico.vertices).astype(np.float32), ico.faces.astype(np.int32))


@pytest.fixture(scope="module")
def textured():
    rng = np.random.default_rng(0)
    noise = rng.random((64, 128, 3)).astype(np.float32)
    texture = np.kron(noise, np.ones((4, 4, 1), np.float32))  # blotches a few pixels wide in every photo
    return _photos(0.15 + 0.7 * texture)


def test_a_too_large_hull_moves_onto_the_textured_surface(textured):
    cameras, photos = textured
    hull = _bloated(1.08)  # outside the sphere by 0.08 everywhere, as a hull is outside the object
    refined = refine_by_photo_consistency(hull, lambda i: photos[i], cameras, RefineConfig(depth=0.05))
    before = np.abs(np.linalg.norm(hull.positions, axis=1) - 1)
    after = np.abs(np.linalg.norm(refined.mesh.positions, axis=1) - 1)
    assert refined.scored > 0.8  # measured 0.94
    assert np.median(after) < 0.1 * np.median(before) and np.percentile(after, 90) < 0.01  # measured 0.0018, 0.0020
    band = 0.05 * np.linalg.norm(np.ptp(hull.positions, axis=0))
    assert (refined.offset >= 0).all() and refined.offset.max() <= band + 1e-9  # inside the hull, within the band
    np.testing.assert_array_equal(refined.mesh.faces, hull.faces)


def test_a_hull_on_the_surface_stays_there(textured):
    cameras, photos = textured
    hull = _bloated(1.0)
    refined = refine_by_photo_consistency(hull, lambda i: photos[i], cameras, RefineConfig(depth=0.05))
    assert np.median(np.abs(np.linalg.norm(refined.mesh.positions, axis=1) - 1)) < 0.005  # measured 0.002


def test_textureless_photos_leave_the_hull_alone():
    cameras, photos = _photos(np.full((32, 64, 3), 0.5, np.float32))
    hull = _bloated(1.08)
    refined = refine_by_photo_consistency(hull, lambda i: photos[i], cameras, RefineConfig(depth=0.05))
    # no texture, no evidence: only a rim of vertices by the silhouettes scores, and the rest stays on the hull
    assert refined.scored < 0.05 and np.percentile(refined.offset, 95) < 0.005  # measured 0.011, 0.0019


def test_the_capture_chain_refines_only_when_asked():
    from strata.model.capture_model import CaptureConfig, build_capture_model
    from strata.synthetic.turntable import render_view, turntable_cameras

    cameras = turntable_cameras(16, (120, 90))
    shots = [render_view(c) for c in cameras]
    masks = [s[..., 3] > 0 for s in shots]
    small = dict(resolution=48, faces=800, texture=128)
    plain = build_capture_model(lambda i: shots[i][..., :3], masks, cameras, CaptureConfig(**small))
    refined = build_capture_model(lambda i: shots[i][..., :3], masks, cameras,
                                  CaptureConfig(**small, refine=RefineConfig()))
    assert "refine" not in plain.log.stages and refined.log.stages["refine"]["mean_offset"] >= 0

    def volume(mesh):
        p = mesh.positions.astype(np.float64)[mesh.faces]
        return np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6

    assert volume(refined.model.mesh) <= volume(plain.model.mesh) + 1e-9  # never outside the hull
