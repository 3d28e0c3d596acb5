"""Camera: projection and back-projection invert each other; centre, frustum and validation behave."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.errors import InputError


def random_camera(rng: np.random.Generator, width: int = 64, height: int = 48) -> Camera:
    K = np.array([[rng.uniform(40, 90), rng.uniform(-0.5, 0.5), rng.uniform(20, 40)],
                  [0.0, rng.uniform(40, 90), rng.uniform(15, 30)], [0.0, 0.0, 1.0]])
    return Camera(K, Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3), width, height, "cam")


def test_project_and_pixel_to_ray_are_inverse() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        cam = random_camera(rng)
        uv = rng.uniform([-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], size=(50, 2))
        origin, d = cam.pixel_to_ray(uv)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
        depth = rng.uniform(0.5, 20.0, size=(50, 1))
        X = origin + depth * d
        back, z = cam.project(X)
        np.testing.assert_allclose(back, uv, atol=1e-9)
        assert np.all(z > 0)
        # and the other way: a world point lies on the ray through its projection
        X = cam.centre + rng.normal(size=(50, 3)) + 5 * cam.R[2]
        uv, _ = cam.project(X)
        origin, d = cam.pixel_to_ray(uv)
        off = X - origin
        np.testing.assert_allclose(np.linalg.norm(np.cross(off, d), axis=1), 0.0, atol=1e-9)


def test_centre_and_projection_matrix() -> None:
    rng = np.random.default_rng(1)
    cam = random_camera(rng)
    np.testing.assert_allclose(cam.to_camera(cam.centre[None])[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(cam.centre, -cam.R.T @ cam.t)
    X = rng.normal(size=(10, 3)) + cam.centre + 4 * cam.R[2]
    h = np.hstack([X, np.ones((10, 1))]) @ cam.P.T
    uv, z = cam.project(X)
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-9)
    np.testing.assert_allclose(h[:, 2], z * cam.K[2, 2])


def test_points_behind_give_nan_and_fail_frustum() -> None:
    cam = Camera(intrinsics(50.0, 64, 48), np.eye(3), np.zeros(3), 64, 48)
    uv, z = cam.project(np.array([[0.0, 0.0, -1.0]]))
    assert z[0] < 0 and np.all(np.isnan(uv))
    assert not cam.in_frustum(np.array([[0.0, 0.0, -1.0]]))[0]


def test_in_frustum_uses_pixel_centres_at_integers() -> None:
    f, w, h = 100.0, 20, 10
    cam = Camera(np.array([[f, 0, 0.0], [0, f, 0.0], [0, 0, 1]]), np.eye(3), np.zeros(3), w, h)

    def at(u: float, v: float, z: float = 2.0) -> np.ndarray:
        return np.array([[u * z / f, v * z / f, z]])

    assert cam.in_frustum(at(0.0, 0.0))[0]  # centre of pixel (0, 0)
    assert cam.in_frustum(at(-0.49, -0.49))[0]  # still inside pixel (0, 0)
    assert not cam.in_frustum(at(-0.51, 0.0))[0]
    assert cam.in_frustum(at(w - 0.51, h - 0.51))[0]
    assert not cam.in_frustum(at(w - 0.5, 0.0))[0]
    assert not cam.in_frustum(at(0.0, h - 0.5))[0]
    assert not cam.in_frustum(at(0.0, 0.0, 2.0), near=3.0)[0]


def test_look_at_and_intrinsics() -> None:
    K = intrinsics(80.0, 65, 49)
    np.testing.assert_allclose(K[:2, 2], [32.0, 24.0])
    cam = look_at([3.0, -4.0, 2.0], [0.5, 0.2, -0.1], [0.0, 0.0, 1.0], K, 65, 49)
    assert abs(np.linalg.det(cam.R) - 1) < 1e-12
    uv, z = cam.project(np.array([[0.5, 0.2, -0.1], [0.5, 0.2, 0.9]]))
    np.testing.assert_allclose(uv[0], [32.0, 24.0], atol=1e-9)  # the target is on the optical axis
    assert z[0] > 0
    assert uv[1, 1] < uv[0, 1]  # world up points up in the image (y down)


@pytest.mark.parametrize(("change", "field"), [
    ({"K": np.diag([np.nan, 1.0, 1.0])}, "cam.K"),
    ({"t": [0.0, np.inf, 0.0]}, "cam.t"),
    ({"K": np.diag([-5.0, 5.0, 1.0])}, "cam.K"),
    ({"K": np.array([[5.0, 0, 1], [0, 5, 1], [0, 0, 2]])}, "cam.K"),
    ({"R": np.diag([1.0, 1.0, -1.0])}, "cam.R"),
    ({"R": 1.01 * np.eye(3)}, "cam.R"),
    ({"width": 0}, "cam.width/height"),
])
def test_validation_names_the_field(change: dict, field: str) -> None:
    args = {"K": intrinsics(50.0, 64, 48), "R": np.eye(3), "t": np.zeros(3), "width": 64, "height": 48}
    args.update(change)
    with pytest.raises(InputError) as err:
        Camera(**args, name="cam").validated("cams.json")
    assert err.value.source == "cams.json" and err.value.field == field


def test_dict_round_trip_and_errors() -> None:
    cam = random_camera(np.random.default_rng(2))
    back = Camera.from_dict(cam.to_dict(), "x.json")
    for key in ("K", "R", "t"):
        np.testing.assert_array_equal(getattr(back, key), getattr(cam, key))
    assert (back.width, back.height, back.name) == (cam.width, cam.height, cam.name)
    missing_k = cam.to_dict()
    del missing_k["K"]
    broken = [missing_k, cam.to_dict() | {"R": [[1, 0], [0, 1]]}, cam.to_dict() | {"width": 6.5},
              cam.to_dict() | {"height": "48"}, cam.to_dict() | {"t": ["a", 0, 0]}]
    for d, field in zip(broken, ["cam.K", "cam.R", "cam.width", "cam.height", "cam.t"], strict=True):
        with pytest.raises(InputError) as err:
            Camera.from_dict(d, "x.json")
        assert err.value.field == field


@pytest.mark.parametrize(("change", "field", "message"), [
    ({"width": float("nan")}, "cam.width", "expected a finite number, got NaN"),
    ({"height": float("inf")}, "cam.height", "expected a finite number, got Infinity"),
    ({"width": True}, "cam.width", "expected a number, got true"),
    ({"width": 0}, "cam.width", "must be ≥ 1"),
    ({"K": [["50", 0, 31.5], [0, 50, 23.5], [0, 0, 1]]}, "cam.K", "got '50' at [0][0]"),
    ({"t": [True, False, False]}, "cam.t", "got true at [0]"),
    ({"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1e300]]}, "cam.R", "not a rotation"),
    ({"distortion": [0.1, 0, 0, 0, 0]}, "cam.distortion", "lens distortion is not supported"),
    ({"distortion": "none"}, "cam.distortion", "expected a list of N numbers"),
    ({"file": 7}, "camera.file", "expected a non-empty string"),
])
def test_from_dict_refuses_untyped_fields(change, field, message) -> None:
    d = Camera(intrinsics(50.0, 64, 48), np.eye(3), np.zeros(3), 64, 48, "cam").to_dict() | change
    with pytest.raises(InputError) as err:
        Camera.from_dict(d, "cams.json")
    assert err.value.field == field and message in err.value.message, err.value.message
