"""``strata cameras``: perspective cameras from plain photos (pycolmap), checked against known cameras.

A synthetic textured box rendered from known cameras must come back (up to a similarity) with its centres
and focal length; the dino ring against Middlebury's calibration (issue 17's targets); bad input is one line,
exit 2 and no output; the undistortion maps a distorted photo onto its pinhole image.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pycolmap = pytest.importorskip("pycolmap")

from strata.capture.colmap_cameras import (  # noqa: E402 (after the skip: the module needs pycolmap at run time)
    CamerasConfig,
    compare_cameras,
    estimate_cameras,
    ring_pairs,
    undistorted,
)
from strata.capture.formats.middlebury import read_middlebury  # noqa: E402
from strata.capture.formats.native import read_native  # noqa: E402
from strata.capture.hull import HullConfig, visual_hull  # noqa: E402
from strata.capture.segment import threshold_recipe  # noqa: E402
from strata.cli import main  # noqa: E402
from strata.core.images import write_png  # noqa: E402
from strata.eval.silhouette import reprojection_iou  # noqa: E402
from strata.synthetic.textured_object import (  # noqa: E402
    dented_box_sdf,
    ring_cameras,
    sdf_mesh,
    textured_views,
)

# one thread: COLMAP's threaded matching and mapping order their work differently run to run, so only a single
# thread makes the fixed seed give the same cameras (under the suite's load two threads gave a 5 % focal error)
TUNED = ["--camera-model", "SIMPLE_PINHOLE", "--shared-intrinsics", "--threads", "1"]


@pytest.fixture(scope="module")
def box_photos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """12 views of a textured box on a ring at 35° elevation (320×240, f = 416 px), with masks/."""
    folder = tmp_path_factory.mktemp("box") / "photos"
    (folder / "images").mkdir(parents=True)
    (folder / "masks").mkdir()
    mesh = sdf_mesh(dented_box_sdf, np.full(3, -0.6), np.full(3, 0.6), n=48)
    cameras = ring_cameras(12, (320, 240), elevations=(35.0,))
    for cam, rgba in zip(cameras, textured_views(mesh, cameras, feature=0.03), strict=True):
        write_png(folder / "images" / cam.name, rgba[:, :, :3])
        write_png(folder / "masks" / cam.name, rgba[:, :, 3] >= 128)
    return folder, cameras


def test_synthetic_box_cameras_come_back(box_photos: tuple[Path, list], tmp_path: Path,
                                         capsys: pytest.CaptureFixture) -> None:
    folder, truth = box_photos
    assert main(["cameras", str(folder), "-o", str(tmp_path / "cap"), *TUNED]) == 0
    out = capsys.readouterr().out
    assert "12/12 views registered" in out and "masks: yes" in out
    capture = read_native(tmp_path / "cap")
    assert capture.masks is not None and len(capture) == 12
    by_name = {cam.name: cam for cam in truth}
    c = compare_cameras(capture.cameras, [by_name[cam.name] for cam in capture.cameras])
    assert abs(c.focal_error) < 0.01
    assert c.centre_errors.max() < 0.01
    for cam in capture.cameras:  # Strata's convention: the principal point at the centre of a 320×240 image
        assert np.allclose(cam.K[:2, 2], [159.5, 119.5])
    # The same photos' masks came through unchanged (no distortion: the photos are copied byte for byte).
    assert (tmp_path / "cap" / "masks" / "view_000.png").read_bytes() == (folder / "masks" / "view_000.png"
                                                                          ).read_bytes()


def _hull_iou(capture) -> np.ndarray:
    """Per view, the reprojection IoU of the visual hull of the capture's own masks through its cameras."""
    masks = capture.all_masks()
    hull = visual_hull(capture.cameras, masks, HullConfig(resolution=64))
    return reprojection_iou(hull.mesh.positions, hull.mesh.faces, capture.cameras, masks)


def test_turntable_capture_agrees_with_its_silhouettes(box_photos: tuple[Path, list], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    """End to end: the capture `strata cameras --turntable` writes must carve a hull that reproduces every mask.

    Matched around the ring only, the free cameras of this box fold (seeds 1, 3, 4: centres 44–79 % of the radius
    off, hull IoU 0.81–0.86); the turntable adjustment brings them to ≤ 0.2 % and IoU 0.996 (docs/architecture.md).
    """
    folder, truth = box_photos
    assert main(["cameras", str(folder), "-o", str(tmp_path / "cap"), "--turntable", *TUNED]) == 0
    out = capsys.readouterr().out
    assert "12/12 views registered" in out and "cameras adjusted on one axis" in out
    capture = read_native(tmp_path / "cap")
    ious = _hull_iou(capture)
    assert ious.min() > 0.98, ious
    by_name = {cam.name: cam for cam in truth}
    c = compare_cameras(capture.cameras, [by_name[cam.name] for cam in capture.cameras])
    assert abs(c.focal_error) < 0.01 and c.centre_errors.max() < 0.01


def test_turntable_adjustment_is_refused_off_a_turntable(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A ring that is no turntable (views alternating between 30° and 45° elevation) keeps its free cameras."""
    folder = tmp_path / "photos"
    (folder / "images").mkdir(parents=True)
    mesh = sdf_mesh(dented_box_sdf, np.full(3, -0.6), np.full(3, 0.6), n=48)
    cameras = ring_cameras(12, (320, 240), elevations=(30.0, 45.0))
    for cam, rgba in zip(cameras, textured_views(mesh, cameras, feature=0.03), strict=True):
        write_png(folder / "images" / cam.name, rgba[:, :, :3])
    assert main(["cameras", str(folder), "-o", str(tmp_path / "cap"), "--turntable", "--neighbours", "5",
                 "--seed", "2", *TUNED]) == 0
    out = capsys.readouterr().out
    assert "free cameras kept" in out, out
    capture = read_native(tmp_path / "cap")
    by_name = {cam.name: cam for cam in cameras}
    c = compare_cameras(capture.cameras, [by_name[cam.name] for cam in capture.cameras])
    assert c.centre_errors.max() < 0.02


def test_turntable_pairs_close_the_ring() -> None:
    names = [f"{i}.png" for i in range(6)]
    pairs = ring_pairs(names, 2)
    assert len(pairs) == 12 and ("0.png", "5.png") in pairs and ("0.png", "4.png") in pairs
    assert ("0.png", "3.png") not in pairs


def test_undistortion_maps_the_distorted_photo_onto_the_pinhole_one() -> None:
    camera = pycolmap.Camera(model="SIMPLE_RADIAL", width=160, height=120, params=[150.0, 80.0, 60.0, -0.3])
    pattern = lambda x, y: 127 + 100 * np.sin(15 * x) * np.cos(12 * y)  # noqa: E731 (a function of the ray)
    u, v = np.meshgrid(np.arange(160) + 0.5, np.arange(120) + 0.5)
    rays = camera.cam_from_img(np.column_stack([u.ravel(), v.ravel()]))
    photo = pattern(rays[:, 0], rays[:, 1]).reshape(120, 160, 1).round().astype(np.uint8)
    pinhole, pixels, mask = undistorted(camera, photo, np.ones((120, 160), bool))
    assert pinhole.model.name == "PINHOLE" and mask is not None
    fx, fy, cx, cy = pinhole.params
    pu, pv = np.meshgrid(np.arange(pinhole.width) + 0.5, np.arange(pinhole.height) + 0.5)
    expected = pattern((pu - cx) / fx, (pv - cy) / fy)
    inner = (slice(2, -2), slice(2, -2))  # the border samples the photo's edge
    assert np.abs(pixels[inner].astype(float).squeeze() - expected[inner]).mean() < 2.0
    # Against the distorted photo taken as if it had no distortion, the error is large: the test can fail.
    naive = pattern((u - 80.0) / 150.0, (v - 60.0) / 150.0)  # the photo read as a pinhole (k ignored)
    assert np.abs(photo[:, :, 0].astype(float) - naive)[inner].mean() > 10.0


def _photos(tmp_path: Path, n: int, corrupt: bool = False) -> Path:
    folder = tmp_path / "photos"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(n):
        write_png(folder / f"p{i}.png", rng.integers(0, 255, (60, 80, 3), dtype=np.uint8))
    if corrupt:
        (folder / "p1.png").write_bytes((folder / "p1.png").read_bytes()[:100])
    return folder


@pytest.mark.parametrize(("make", "named"), [
    (lambda t: _photos(t, 0), "photos: no photos"),
    (lambda t: _photos(t, 2), "2 photos"),
    (lambda t: _photos(t, 3, corrupt=True), "p1.png"),
    (lambda t: _photos(t, 4), "no model"),  # unrelated noise images: nothing registers
    (lambda t: t / "absent", "PHOTOS: no such folder"),
])
def test_bad_input_is_one_line_and_leaves_nothing(tmp_path: Path, capsys: pytest.CaptureFixture, make,
                                                  named: str) -> None:
    src = make(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["cameras", str(src), "-o", str(tmp_path / "out")]) == 2
    out, err = capsys.readouterr()
    assert not out.strip() and len(err.strip().splitlines()) == 1, err
    assert err.startswith("strata cameras: error: ") and named in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert not any(p.suffix == ".db" for p in Path(src).parent.rglob("*")), "no COLMAP database beside the photos"


def test_output_is_not_overwritten(box_photos: tuple[Path, list], tmp_path: Path,
                                   capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "keep.txt").write_text("mine")
    assert main(["cameras", str(box_photos[0]), "-o", str(tmp_path / "mine")]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (tmp_path / "mine" / "keep.txt").read_text() == "mine"


def test_dino_ring_against_middlebury(dino_dir: Path, tmp_path: Path) -> None:
    """Issue 17's targets: ≥ 14 of 16 views, focal within 5 %, every centre within 2 % of the ring's radius; and
    the silhouettes agree through the cameras as well as through Middlebury's (hull IoU min 0.972 there).
    Measured over seeds 1–4: 16/16, focal within 1 %, worst centre 0.54–0.62 %, IoU min 0.973–0.975."""
    config = CamerasConfig(camera_model="SIMPLE_PINHOLE", shared_intrinsics=True, turntable=True)
    result = estimate_cameras(dino_dir, tmp_path, config)
    truth = {p.name: cam for p, cam in zip(*(lambda c: (c.images, c.cameras))(read_middlebury(dino_dir)),
                                            strict=True)}
    cams = result.capture.cameras
    assert len(cams) >= 14 and result.turntable
    c = compare_cameras(cams, [truth[cam.name] for cam in cams])
    assert abs(c.focal_error) < 0.05
    assert c.centre_errors.max() < 0.02
    masks = [threshold_recipe(result.capture.image(i), 0.19) for i in range(len(cams))]
    hull = visual_hull(cams, masks, HullConfig(resolution=64))
    assert reprojection_iou(hull.mesh.positions, hull.mesh.faces, cams, masks).min() > 0.95
