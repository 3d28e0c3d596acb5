"""NeRF / nerfstudio ``transforms*.json``: OpenGL → OpenCV conversion, exact round trip, lego, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from camera_cases import assert_same_cameras, random_cameras

from strata.capture.formats.native import read_native
from strata.capture.formats.nerf import read_nerf
from strata.cli import main
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import write_png

W, H = 12, 10
GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def c2w_gl(cam: Camera) -> list[list[float]]:
    M = np.eye(4)
    M[:3, :3] = cam.R.T @ GL_TO_CV
    M[:3, 3] = cam.centre
    return M.tolist()


def write_frames(folder: Path, cameras: list[Camera], name: str = "transforms.json", **top) -> Path:
    """A nerfstudio-style file with per-frame intrinsics in its own (pixel-corner) convention."""
    (folder / "images").mkdir(parents=True, exist_ok=True)
    frames = []
    for cam in cameras:
        write_png(folder / "images" / cam.name, np.full((cam.height, cam.width, 3), 7, dtype=np.uint8))
        frames.append({"file_path": f"images/{cam.name}", "transform_matrix": c2w_gl(cam),
                       "fl_x": cam.K[0, 0], "fl_y": cam.K[1, 1], "cx": cam.K[0, 2] + 0.5, "cy": cam.K[1, 2] + 0.5,
                       "w": cam.width, "h": cam.height})
    path = folder / name
    path.write_text(json.dumps({**top, "frames": frames}))  # json writes floats with their full repr
    return path


def test_opengl_camera_becomes_opencv(tmp_path: Path) -> None:
    """Identity camera-to-world at z = 5: OpenGL looks down -z, so the origin is straight ahead, +y is up."""
    write_png(tmp_path / "a.png", np.zeros((H, W, 3), dtype=np.uint8))
    M = np.eye(4)
    M[2, 3] = 5.0
    (tmp_path / "transforms.json").write_text(json.dumps(
        {"camera_angle_x": 1.0, "frames": [{"file_path": "a", "transform_matrix": M.tolist()}]}))
    cam = read_nerf(tmp_path).cameras[0]
    np.testing.assert_allclose(cam.centre, [0.0, 0.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(cam.K[0, 0], (W / 2) / math.tan(0.5), rtol=1e-12)
    np.testing.assert_allclose(cam.K[:2, 2], [(W - 1) / 2, (H - 1) / 2])  # image centre, integer pixel centres
    uv, z = cam.project(np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    assert z[0] == pytest.approx(5.0)
    np.testing.assert_allclose(uv[0], cam.K[:2, 2], atol=1e-12)
    assert uv[1, 1] < uv[0, 1] and uv[1, 0] == pytest.approx(uv[0, 0])  # +y world is up in the image
    assert uv[2, 0] > uv[0, 0]  # +x world is right


def test_nerfstudio_round_trip(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(6), [f"f{i}.png" for i in range(6)], W, H)
    source = write_frames(tmp_path / "ns", cams)
    capture = read_nerf(tmp_path / "ns")
    assert capture.source == str(source) and capture.masks is None
    assert_same_cameras(cams, capture.cameras)


def test_camera_angle_round_trip_without_size_or_suffix(tmp_path: Path) -> None:
    fx = 31.25
    cams = random_cameras(np.random.default_rng(7), [f"f{i}.png" for i in range(4)], W, H, focal=fx)
    folder = tmp_path / "blender"
    (folder / "train").mkdir(parents=True)
    for cam in cams:
        write_png(folder / "train" / cam.name, np.zeros((H, W, 4), dtype=np.uint8))
    frames = [{"file_path": f"./train/{Path(c.name).stem}", "transform_matrix": c2w_gl(c)} for c in cams]
    doc = {"camera_angle_x": 2 * math.atan(0.5 * W / fx), "frames": frames}
    (folder / "transforms_train.json").write_text(json.dumps(doc))
    (folder / "transforms_test.json").write_text(json.dumps({"frames": []}))
    assert_same_cameras(cams, read_nerf(folder).cameras)  # transforms_train.json is preferred over _test


def test_camera_angle_y_and_frame_override(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(8), [f"f{i}.png" for i in range(2)], W, H)
    source = write_frames(tmp_path, cams)
    doc = json.loads(source.read_text())
    for frame in doc["frames"]:
        for key in ("fl_x", "fl_y", "cx", "cy", "w", "h"):
            del frame[key]
    doc["camera_angle_x"], doc["camera_angle_y"] = 1.0, 0.8
    doc["frames"][1]["camera_angle_x"] = 0.5
    source.write_text(json.dumps(doc))
    a, b = read_nerf(source).cameras
    assert a.K[0, 0] == pytest.approx(W / 2 / math.tan(0.5)) and a.K[1, 1] == pytest.approx(H / 2 / math.tan(0.4))
    assert b.K[0, 0] == pytest.approx(W / 2 / math.tan(0.25))


def test_import_to_native_reads_the_same(tmp_path: Path) -> None:
    cams = random_cameras(np.random.default_rng(9), [f"f{i}.png" for i in range(3)], W, H)
    write_frames(tmp_path / "ns", cams)
    assert main(["import", str(tmp_path / "ns"), "-o", str(tmp_path / "native")]) == 0
    assert_same_cameras(cams, read_native(tmp_path / "native").cameras)


def test_lego_centroid_rays_meet(lego_dir: Path) -> None:
    """Rays through the alpha-mask centroids of all 100 views pass close to one point inside every mask.

    Centroids of a 3D object's silhouettes are not projections of one point, so the rays do not meet exactly:
    measured median distance 0.104 and maximum 0.240 scene units (lego spans about 2 units, cameras at 4.03).
    A camera looking backwards (no y/z flip) puts that point outside every mask; an upside-down one (y not
    flipped) turns the world's up (+z) downwards in the image.
    """
    capture = read_nerf(lego_dir)
    assert len(capture) == 100 and all((c.width, c.height) == (800, 800) for c in capture.cameras)
    masks = capture.all_masks()
    origins, directions = [], []
    for cam, mask in zip(capture.cameras, masks, strict=True):
        v, u = np.nonzero(mask)
        origin, d = cam.pixel_to_ray(np.array([[u.mean(), v.mean()]]))
        origins.append(origin)
        directions.append(d[0])
    C, D = np.array(origins), np.array(directions)
    P = np.eye(3) - D[:, :, None] * D[:, None, :]  # projectors orthogonal to each ray
    X = np.linalg.solve(P.sum(axis=0), np.einsum("nij,nj->i", P, C))  # argmin Σ |P_i (X - C_i)|²
    distance = np.linalg.norm(np.cross(X - C, D), axis=1)
    assert np.median(distance) < 0.15 and distance.max() < 0.3, (np.median(distance), distance.max())
    for cam, mask in zip(capture.cameras, masks, strict=True):
        uv, z = cam.project(X[None])
        u, v = np.round(uv[0]).astype(int)
        assert z[0] > 0 and mask[v, u], cam.name
        assert cam.R[1] @ [0.0, 0.0, 1.0] < 0, cam.name  # world up (+z) points up the image (-y)


def _one_frame(tmp_path: Path, **changes) -> Path:
    source = write_frames(tmp_path, random_cameras(np.random.default_rng(10), [f"f{i}.png" for i in range(1)], W, H))
    doc = json.loads(source.read_text())
    doc["frames"][0].update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del doc["frames"][0][key]
    source.write_text(json.dumps(doc))
    return source


BAD_MATRIX = np.diag([2.0, 2.0, 2.0, 1.0]).tolist()


@pytest.mark.parametrize(("changes", "field", "message"), [
    ({"fl_x": None}, "fl_x", "no focal length"),
    ({"fl_x": float("nan")}, "frames[0] (images/f0.png).fl_x", "finite"),
    ({"fl_y": -3.0}, "frames[0] (images/f0.png).fl_y", "positive"),
    ({"w": 12.5}, "frames[0] (images/f0.png).w", "whole"),
    ({"transform_matrix": [[float("nan")] * 4] * 4}, "frames[0] (images/f0.png).transform_matrix", "non-finite"),
    ({"transform_matrix": BAD_MATRIX}, "frames[0] (images/f0.png).transform_matrix", "not a rotation"),
    ({"transform_matrix": [[1, 0], [0, 1]]}, "frames[0] (images/f0.png).transform_matrix", "4×4"),
    ({"transform_matrix": None}, "frames[0] (images/f0.png).transform_matrix", "missing"),
    ({"k1": 0.01}, "frames[0] (images/f0.png).k1", "distortion"),
    ({"camera_model": "OPENCV_FISHEYE"}, "frames[0] (images/f0.png).camera_model", "not a pinhole"),
    ({"file_path": "images/nothing"}, "frames[0].file_path", "no such image"),
    ({"file_path": None}, "frames[0].file_path", "missing"),
])
def test_errors_name_frame_and_field(tmp_path: Path, changes: dict, field: str, message: str) -> None:
    source = _one_frame(tmp_path, **changes)
    with pytest.raises(InputError, match=message) as err:
        read_nerf(tmp_path)
    assert err.value.source == str(source) and err.value.field == field


def test_file_level_errors(tmp_path: Path) -> None:
    (tmp_path / "transforms_a.json").write_text(json.dumps({"frames": []}))
    with pytest.raises(InputError, match="frames") as err:
        read_nerf(tmp_path)
    assert err.value.source == str(tmp_path / "transforms_a.json")
    (tmp_path / "transforms_b.json").write_text("[]")
    with pytest.raises(InputError, match="pass the one to use"):
        read_nerf(tmp_path)
    with pytest.raises(InputError, match="expected an object"):
        read_nerf(tmp_path / "transforms_b.json")
