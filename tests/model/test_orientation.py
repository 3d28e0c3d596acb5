"""The capture's up from its cameras, the rotation to glTF's +Y up, and smooth normals across atlas seams."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera
from strata.core.mesh import uv_sphere
from strata.model.orientation import capture_orientation, capture_up, welded_vertex_normals
from strata.synthetic.turntable import turntable_cameras


def _moved(cameras: list[Camera], world: np.ndarray, roll_degrees: float = 0.0) -> list[Camera]:
    """The same photos with the world turned by ``world`` (X' = Q X) and each image rolled about its axis."""
    roll = Rotation.from_euler("z", roll_degrees, degrees=True).as_matrix()
    return [Camera(c.K, roll @ c.R @ world.T, roll @ c.t, c.width, c.height, c.name) for c in cameras]


def test_a_z_up_turntable_stands_up_along_y():
    cameras = turntable_cameras(24)
    o = capture_orientation(cameras, np.zeros(3))
    np.testing.assert_allclose(o.up, [0, 0, 1])
    assert o.image_axis == "-y"
    np.testing.assert_allclose(o.rotation @ o.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(o.rotation) == pytest.approx(1)
    np.testing.assert_allclose(o.rotation @ [0, 0, 1], [0, 1, 0], atol=1e-12)  # capture up → glTF +Y
    front = cameras[0].centre / np.linalg.norm(cameras[0].centre)
    front[2] = 0
    np.testing.assert_allclose(o.rotation @ (front / np.linalg.norm(front)), [0, 0, 1], atol=1e-12)  # first photo → +Z


def test_up_follows_the_world_and_is_exact_off_the_axes():
    world = Rotation.from_euler("xyz", [35, -20, 50], degrees=True).as_matrix()
    up, estimate, axis = capture_up(_moved(turntable_cameras(24), world), np.zeros(3))
    np.testing.assert_allclose(up, world @ [0, 0, 1], atol=1e-9)  # far from every axis: no snapping
    assert axis == "-y" and np.linalg.norm(estimate) > 0.5


@pytest.mark.parametrize("roll", [90.0, -90.0])
def test_portrait_photos_still_find_up(roll):
    # every image turned a quarter: image ±x is now the world's up; the cameras' side (above) settles the sign
    cameras = _moved(turntable_cameras(24), np.eye(3), roll)
    up, _, axis = capture_up(cameras, np.zeros(3))
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-9)
    assert axis in ("+x", "-x")


def test_images_rolled_every_way_leave_up_unknown():
    cameras = turntable_cameras(24)
    rolled = [_moved([c], np.eye(3), 360.0 * k / len(cameras) + 17)[0] for k, c in enumerate(cameras)]
    o = capture_orientation(rolled, np.zeros(3))
    assert o.up is None and np.array_equal(o.rotation, np.eye(3)) and "unknown" in o.summary()


def test_a_slightly_tilted_frame_snaps_to_its_axis():
    world = Rotation.from_euler("x", 6, degrees=True).as_matrix()  # 6° < SNAP_DEGREES
    up, estimate, _ = capture_up(_moved(turntable_cameras(24), world), np.zeros(3))
    np.testing.assert_allclose(up, [0, 0, 1])
    assert np.degrees(np.arccos(estimate @ [0, 0, 1] / np.linalg.norm(estimate))) == pytest.approx(6, abs=1e-6)


def test_smooth_normals_agree_across_seams_and_follow_the_surface():
    sphere = uv_sphere(1.0, 16, 32)  # its seam column and poles are split vertices
    normals = welded_vertex_normals(sphere.positions, sphere.faces)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-6)
    used = np.unique(sphere.faces)
    radial = sphere.positions / np.linalg.norm(sphere.positions, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", normals, radial)[used].min() > 0.99  # a sphere's smooth normal is its radius
    _, first, inverse = np.unique(sphere.positions, axis=0, return_index=True, return_inverse=True)
    np.testing.assert_array_equal(normals, normals[first][inverse.reshape(-1)])  # copies of a point agree


def test_a_captured_model_opens_with_the_captures_up(tmp_path):
    """strata view / render (without cameras) orbit a captured model about its capture's up (issue 12)."""
    from strata.exchange.model_file import write_model_glb
    from strata.exchange.scene_file import load_scene
    from strata.synthetic.glossy import GlossyModel

    path = tmp_path / "m.glb"
    orientation = capture_orientation(turntable_cameras(24), np.zeros(3))  # a z-up turntable
    write_model_glb(path, GlossyModel(size=(16, 32), views=24, basis=(2, 1, 1)).build().stored(), orientation)
    np.testing.assert_allclose(load_scene(path).up, orientation.up, atol=1e-9)
    plain = tmp_path / "plain.glb"
    write_model_glb(plain, GlossyModel(size=(16, 32), views=24, basis=(2, 1, 1)).build().stored())
    assert load_scene(plain).up == (0.0, 1.0, 0.0)  # files without a rotation: as before
