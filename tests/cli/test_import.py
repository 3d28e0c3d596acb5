"""``strata import``: converts any layout to a native folder, prints one summary line, and on bad input
prints exactly one error line naming the file and field, exits non-zero and leaves no output behind."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.images import read_image, write_png

PAR_LINE = "{name} 5 0 3 0 5 2 0 0 1 1 0 0 0 1 0 0 0 1 0 0 {z}"


def middlebury(folder: Path, n: int = 3, count: int | None = None) -> Path:
    folder.mkdir(parents=True)
    lines = [str(n if count is None else count)]
    for i in range(n):
        write_png(folder / f"v{i}.png", np.full((5, 7, 3), 20 * i, dtype=np.uint8))
        lines.append(PAR_LINE.format(name=f"v{i}.png", z=2 + i))
    (folder / "v_par.txt").write_text("\n".join(lines) + "\n")
    return folder


def nerf(folder: Path, **top) -> Path:
    folder.mkdir(parents=True)
    frames = []
    for i in range(2):
        pixels = np.zeros((5, 7, 4), dtype=np.uint8)
        pixels[1:4, 2:5, 3] = 255
        write_png(folder / f"r_{i}.png", pixels)
        M = np.eye(4)
        M[2, 3] = 3.0 + i
        frames.append({"file_path": f"./r_{i}", "transform_matrix": M.tolist()})
    (folder / "transforms.json").write_text(json.dumps({**top, "frames": frames}))
    return folder


def run(capsys: pytest.CaptureFixture, *args: str | Path) -> tuple[int, list[str], list[str]]:
    rc = main(["import", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out.splitlines(), err.splitlines()


def test_help(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["import", "--help"])
    assert exit_.value.code == 0
    assert "SRC" in capsys.readouterr().out


def test_summary_line_and_masks(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc, out, err = run(capsys, nerf(tmp_path / "n", camera_angle_x=1.0), "-o", tmp_path / "a")
    assert rc == 0 and not err and len(out) == 1
    assert "nerf" in out[0] and "2 views" in out[0] and "masks: yes" in out[0]
    native = read_native(tmp_path / "a")
    assert native.masks is not None and native.mask(0).sum() == 9
    rc, out, _ = run(capsys, middlebury(tmp_path / "m"), "-o", tmp_path / "b")
    assert rc == 0 and "middlebury" in out[0] and "3 views" in out[0] and "masks: no" in out[0]
    assert len(read_native(tmp_path / "b")) == 3


def test_native_round_trip_and_dino(tmp_path: Path, capsys: pytest.CaptureFixture, dino_dir: Path) -> None:
    rc, _, _ = run(capsys, dino_dir, "-o", tmp_path / "dino")
    assert rc == 0
    first = read_native(tmp_path / "dino")
    rc, out, _ = run(capsys, tmp_path / "dino", "-o", tmp_path / "again")
    assert rc == 0 and "native" in out[0] and "16 views" in out[0]
    second = read_native(tmp_path / "again")
    for a, b in zip(first.cameras, second.cameras, strict=True):
        assert a.name == b.name and np.array_equal(a.K, b.K) and np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t)


def test_existing_output(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    src = middlebury(tmp_path / "m")
    assert run(capsys, src, "-o", tmp_path / "out")[0] == 0
    rc, _, err = run(capsys, src, "-o", tmp_path / "out")
    assert rc != 0 and len(err) == 1 and "--overwrite" in err[0]
    assert run(capsys, src, "-o", tmp_path / "out", "--overwrite")[0] == 0
    (tmp_path / "precious").mkdir()
    (tmp_path / "precious" / "keep.txt").write_text("mine")
    rc, _, err = run(capsys, src, "-o", tmp_path / "precious", "--overwrite")
    assert rc != 0 and len(err) == 1 and "refusing" in err[0]
    assert (tmp_path / "precious" / "keep.txt").read_text() == "mine"


def _count_mismatch(tmp_path: Path) -> tuple[Path, str, str]:
    return middlebury(tmp_path / "src", n=3, count=4), "v_par.txt", "line 1 (count)"


def _native_extra_image(tmp_path: Path) -> tuple[Path, str, str]:
    assert main(["import", str(middlebury(tmp_path / "mb")), "-o", str(tmp_path / "src")]) == 0
    write_png(tmp_path / "src" / "images" / "stray.png", np.zeros((5, 7), dtype=np.uint8))
    return tmp_path / "src", "cameras.json", "cameras"


def _truncated_image(tmp_path: Path) -> tuple[Path, str, str]:
    src = middlebury(tmp_path / "src")
    data = (src / "v1.png").read_bytes()
    (src / "v1.png").write_bytes(data[: len(data) // 2])
    return src, "v1.png", "image"


def _non_finite(tmp_path: Path) -> tuple[Path, str, str]:
    src = middlebury(tmp_path / "src")
    par = src / "v_par.txt"
    good, bad = PAR_LINE.format(name="v2.png", z=4), PAR_LINE.format(name="v2.png", z="inf")
    par.write_text(par.read_text().replace(good, bad))
    return src, "v_par.txt", "line 4 (v2.png).t"


def _unknown_layout(tmp_path: Path) -> tuple[Path, str, str]:
    (tmp_path / "src").mkdir()
    write_png(tmp_path / "src" / "photo.png", np.zeros((5, 7), dtype=np.uint8))
    return tmp_path / "src", "src", "layout"


def _missing_focal(tmp_path: Path) -> tuple[Path, str, str]:
    return nerf(tmp_path / "src"), "transforms.json", "fl_x"


def _missing_native_field(tmp_path: Path) -> tuple[Path, str, str]:
    assert main(["import", str(middlebury(tmp_path / "mb")), "-o", str(tmp_path / "src")]) == 0
    entries = json.loads((tmp_path / "src" / "cameras.json").read_text())
    del entries[1]["R"]
    (tmp_path / "src" / "cameras.json").write_text(json.dumps(entries))
    return tmp_path / "src", "cameras.json", "v1.png.R"


def _huge_image_header(tmp_path: Path) -> tuple[Path, str, str]:
    import struct
    import zlib

    src = middlebury(tmp_path / "src")
    ihdr = struct.pack(">IIBBBBB", 50_000, 50_000, 8, 2, 0, 0, 0)
    data = bytearray((src / "v1.png").read_bytes())
    data[16:33] = ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF)  # a 2.5-gigapixel header
    (src / "v1.png").write_bytes(bytes(data))
    return src, "v1.png", "image"


def _native_src(tmp_path: Path) -> Path:
    assert main(["import", str(middlebury(tmp_path / "mb")), "-o", str(tmp_path / "src")]) == 0
    return tmp_path / "src"


def _deep_cameras_json(tmp_path: Path) -> tuple[Path, str, str]:
    src = _native_src(tmp_path)
    (src / "cameras.json").write_text("[" * 100_000 + "]" * 100_000)
    return src, "cameras.json", "JSON"


def _nan_width(tmp_path: Path) -> tuple[Path, str, str]:
    src = _native_src(tmp_path)
    text = (src / "cameras.json").read_text()
    assert '"width": 7' in text
    (src / "cameras.json").write_text(text.replace('"width": 7', '"width": NaN', 1))
    return src, "cameras.json", "v0.png.width"


def _light_file_list(tmp_path: Path) -> tuple[Path, str, str]:
    src = _native_src(tmp_path)
    (src / "lights.json").write_text(json.dumps([{"file": ["v0.png"], "direction": [0, 0, 1]}]))
    return src, "lights.json", "lights[0].file"


def _light_intensity_zero(tmp_path: Path) -> tuple[Path, str, str]:
    src = _native_src(tmp_path)
    lights = [{"file": f"v{i}.png", "direction": [0, 0, 1], "intensity": 0} for i in range(3)]
    (src / "lights.json").write_text(json.dumps(lights))
    return src, "lights.json", "v0.png.intensity"


@pytest.mark.parametrize("make", [_count_mismatch, _native_extra_image, _truncated_image, _non_finite,
                                  _unknown_layout, _missing_focal, _missing_native_field, _huge_image_header,
                                  _deep_cameras_json, _nan_width, _light_file_list, _light_intensity_zero])
def test_bad_input_is_one_line_and_leaves_nothing(tmp_path: Path, capsys: pytest.CaptureFixture, make) -> None:
    src, file, field = make(tmp_path)
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, out, err = run(capsys, src, "-o", tmp_path / "dst")
    assert rc != 0 and not out
    assert len(err) == 1, err
    assert f"{file}: {field}: " in err[0], err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "no output and no temporary folder is left"


# A COLMAP model with lens distortion, rendered by hand: a textured plane Z = 0 seen by four turned views. Wide views
# (f = 50 px on 96 × 72: corner rays 50° off axis) so that k = -0.05 moves the corners by ~4 px, a texture
# whose period (~14 px) a bilinear resampling keeps to ≥ 30 dB, and as the alpha mask an off-centre disc whose edge
# runs through the outer parts of the views, where the distortion is largest.
DW, DH = 96, 72
DISTORTED_CAMERAS = {  # CAMERA_ID: (MODEL, PARAMS) in COLMAP's pixel convention (top-left pixel centre at 0.5)
    1: ("SIMPLE_RADIAL", (50.0, 48.0, 36.0, -0.05)),
    2: ("OPENCV", (52.0, 51.0, 47.0, 37.0, -0.08, 0.01, 0.002, -0.001)),
    3: ("PINHOLE", (50.0, 50.0, 48.0, 36.0)),
}
DISTORTED_VIEWS = {"a.png": (1, (0.10, -0.05, 0.0)), "b.png": (2, (-0.10, 0.08, 0.3)), "c.png": (3, (0.0, 0.1, -0.2)),
                   "d.png": (1, (-0.05, -0.12, 0.1))}  # NAME: (CAMERA_ID, small Euler angles of the pose)


def _pose(angles: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """World → camera (R, t) of a camera 3 units in front of the plane Z = 0, looking at it, slightly turned."""
    R = Rotation.from_euler("xyz", angles).as_matrix()
    return R, -R @ np.array([0.2, -0.1, -3.0])


def _plane(rays: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """RGBA (uint8) where camera rays (…, 3) meet the textured plane Z = 0; alpha is the disc."""
    centre, dirs = -R.T @ t, rays @ R  # world ray directions Rᵀ d
    X = centre + (-centre[2] / dirs[..., 2])[..., None] * dirs
    x, y = X[..., 0], X[..., 1]
    rgb = np.stack([0.5 + 0.35 * np.cos(2 * np.pi * x / 0.8) * np.cos(2 * np.pi * y / 0.8),
                    0.5 + 0.35 * np.sin(2 * np.pi * (x + y) / 1.1), 0.5 + 0.35 * np.cos(2 * np.pi * y / 1.3)], -1)
    alpha = ((x - 0.6) ** 2 + (y - 0.3) ** 2 < 2.0 ** 2)[..., None]
    return np.concatenate([np.round(rgb * 255), alpha * 255.0], -1).astype(np.uint8)


def _pixel_grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))


def _pinhole_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Camera rays through Strata's pixel centres (integers): K⁻¹ (u, v, 1)."""
    u, v = _pixel_grid(width, height)
    return np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T


def _distorted_rays(model: str, params: tuple[float, ...]) -> np.ndarray:
    """Camera rays through the pixel centres of a COLMAP camera: its distortion inverted here, not by pycolmap.

    OpenCV's model (SIMPLE_RADIAL and PINHOLE are special cases): x_d = x (1 + k1 r² + k2 r⁴) + 2 p1 x y +
    p2 (r² + 2x²), y_d likewise; solved for (x, y) by fixed-point iteration, which converges for this mild
    distortion (checked).
    """
    fx, fy, cx, cy, k1, k2, p1, p2 = {"SIMPLE_RADIAL": lambda f, cx, cy, k: (f, f, cx, cy, k, 0, 0, 0),
                                      "OPENCV": lambda *p: p, "PINHOLE": lambda *p: (*p, 0, 0, 0, 0)}[model](*params)
    u, v = _pixel_grid(DW, DH)
    xd, yd = (u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy

    def distort(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2
        return radial, 2 * p1 * x * y + p2 * (r2 + 2 * x * x), p1 * (r2 + 2 * y * y) + 2 * p2 * x * y

    x, y = xd.copy(), yd.copy()
    for _ in range(200):
        radial, tx, ty = distort(x, y)
        x, y = (xd - tx) / radial, (yd - ty) / radial
    radial, tx, ty = distort(x, y)
    assert max(np.abs(x * radial + tx - xd).max(), np.abs(y * radial + ty - yd).max()) < 1e-12
    return np.stack([x, y, np.ones_like(x)], -1)


def distorted_colmap(folder: Path) -> Path:
    """The COLMAP folder (cameras.txt, images.txt, points3D.txt in sparse/0, photos in images/)."""
    (folder / "sparse" / "0").mkdir(parents=True)
    (folder / "images").mkdir()
    (folder / "sparse" / "0" / "cameras.txt").write_text("".join(
        f"{i} {model} {DW} {DH} {' '.join(map(repr, params))}\n" for i, (model, params) in DISTORTED_CAMERAS.items()))
    lines = []
    for n, (name, (camera_id, angles)) in enumerate(DISTORTED_VIEWS.items(), start=1):
        R, t = _pose(angles)
        write_png(folder / "images" / name, _plane(_distorted_rays(*DISTORTED_CAMERAS[camera_id]), R, t))
        x, y, z, w = Rotation.from_matrix(R).as_quat()  # scipy: scalar last
        lines += [f"{n} {' '.join(repr(float(v)) for v in (w, x, y, z, *t))} {camera_id} {name}", ""]
    (folder / "sparse" / "0" / "images.txt").write_text("\n".join(lines) + "\n")
    (folder / "sparse" / "0" / "points3D.txt").write_text("# no points: the importer does not read them\n")
    return folder


def off_edge(mask: np.ndarray, expected: np.ndarray) -> int:
    """Pixels where ``mask`` differs from ``expected`` and no 4-neighbour of ``expected`` takes the other value:
    disagreements further than one pixel from the expected edge (a resampled edge may move by half a pixel)."""
    pad = np.pad(expected, 1, mode="edge")
    on_edge = np.zeros_like(expected)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        on_edge |= pad[dy:dy + expected.shape[0], dx:dx + expected.shape[1]] != expected
    return int(np.sum((mask != expected) & ~on_edge))


def psnr(a: np.ndarray, b: np.ndarray, margin: int = 2) -> float:
    """PSNR (dB, peak 255) inside a ``margin``-pixel border, where a resampling has no neighbours to use."""
    inside = (slice(margin, -margin), slice(margin, -margin))
    mse = np.mean((a[inside].astype(np.float64) - b[inside].astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse)) if mse > 0 else np.inf


def test_distorted_colmap_is_undistorted_to_pinholes(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("pycolmap")
    src = distorted_colmap(tmp_path / "colmap")
    before = sorted(p.relative_to(src) for p in src.rglob("*"))
    rc, out, err = run(capsys, src, "-o", tmp_path / "native")
    assert rc == 0 and not err and len(out) == 2, (out, err)
    assert "4 views, masks: yes" in out[0] and out[1] == "undistorted 2 cameras to PINHOLE through pycolmap"
    assert sorted(p.relative_to(src) for p in src.rglob("*")) == before, "nothing is written beside the input"
    native = read_native(tmp_path / "native")
    assert [c.name for c in native.cameras] == list(DISTORTED_VIEWS)
    for i, (name, (camera_id, angles)) in enumerate(DISTORTED_VIEWS.items()):
        cam, (R, t) = native.cameras[i], _pose(angles)
        np.testing.assert_allclose(cam.R, R, atol=1e-12)
        np.testing.assert_allclose(cam.t, t, atol=1e-12)
        expected = _plane(_pinhole_rays(cam.K, cam.width, cam.height), R, t)
        photo = native.image(i)
        assert photo.shape == expected.shape
        # The control: had the import kept the photo and dropped the distortion (a pinhole with the same f, c),
        # the photo would be this far from that camera's rendering.
        model, params = DISTORTED_CAMERAS[camera_id]
        if model == "PINHOLE":
            assert (tmp_path / "native" / "images" / name).read_bytes() == (src / "images" / name).read_bytes()
        else:
            f = np.array(params[:2] if model == "OPENCV" else params[:1] * 2)
            c = np.array(params[2:4] if model == "OPENCV" else params[1:3]) - 0.5
            ignored = _plane(_pinhole_rays(np.array([[f[0], 0, c[0]], [0, f[1], c[1]], [0, 0, 1]]), DW, DH), R, t)
            assert psnr(read_image(src / "images" / name)[..., :3], ignored[..., :3]) < 22.0
        assert psnr(photo[..., :3], expected[..., :3]) >= 35.0, name
        mask = read_image(tmp_path / "native" / "masks" / (Path(name).stem + ".png"))
        assert set(np.unique(mask)) <= {0, 255}, "the mask stays binary (nearest neighbour)"
        assert off_edge(mask[..., 0] > 0, expected[..., 3] > 0) == 0, name


@pytest.mark.parametrize(("model", "params", "message"), [
    ("EQUIRECTANGULAR", "96 72", "pycolmap cannot undistort EQUIRECTANGULAR cameras"),
    ("FISH", "50 48 36", "FISH is not a COLMAP camera model"),
])
def test_a_model_pycolmap_cannot_undistort_is_one_line(tmp_path: Path, run_bad, model: str, params: str,
                                                       message: str) -> None:
    pytest.importorskip("pycolmap")
    src = distorted_colmap(tmp_path / "colmap")
    cameras = src / "sparse" / "0" / "cameras.txt"
    first = cameras.read_text().splitlines()[0]
    cameras.write_text(cameras.read_text().replace(first, f"1 {model} {DW} {DH} {params}"))
    line = run_bad(["import", str(src), "-o", str(tmp_path / "native")], tmp_path / "native")
    assert f"{cameras}: line 1 (camera 1).MODEL: {message}" in line, line


def test_without_pycolmap_distortion_is_one_line(tmp_path: Path, run_bad, monkeypatch: pytest.MonkeyPatch) -> None:
    src = distorted_colmap(tmp_path / "colmap")
    monkeypatch.setitem(sys.modules, "pycolmap", None)  # `import pycolmap` now raises ImportError
    line = run_bad(["import", str(src), "-o", str(tmp_path / "native")], tmp_path / "native")
    assert "pycolmap: import: pycolmap is not installed" in line, line
