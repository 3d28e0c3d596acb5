"""``strata relief build`` (issue 15, the relief route): photos under known lights → one three-tier .glb."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.cli import main
from strata.core.images import read_image, write_png
from strata.eval.relight import psnr
from strata.exchange.model_file import read_any_glb
from strata.model.photometric_stereo import read_normal_png
from tests.fixtures.lit_captures import relief_capture, write_lit_capture

SIZE = 32


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("relief")
    photos, lights = relief_capture(count=14, size=SIZE)
    capture = write_lit_capture(root / "capture", photos, lights)
    model, normals = root / "relief.glb", root / "normals.png"
    assert main(["relief", "build", str(capture), "-o", str(model), "--normal-png", str(normals),
                 "--basis", "6,2,2"]) == 0
    return root, capture, model, normals, photos, lights


def test_the_file_holds_all_three_tiers_placed_in_the_capture(built):
    _, _, model, _, _, _ = built
    stored = read_any_glb(model)
    assert stored.appearance is not None and stored.plane is not None
    dmap = stored.model
    assert dmap.height.shape == (SIZE, SIZE) and dmap.height.min() >= 0  # the object stands on the base plane
    # relief_capture's true height is 0.08 sin(9x) cos(7y) over a unit-wide image: the recovered one follows it
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    truth = 0.08 * np.sin(9 * x) * np.cos(7 * y)
    assert np.corrcoef(dmap.height.ravel(), truth.ravel())[0, 1] > 0.95  # measured 0.99
    assert np.ptp(dmap.height) == pytest.approx(np.ptp(truth), rel=0.25)


def test_rendered_from_the_capture_camera_it_looks_like_a_photo(built, tmp_path):
    _, capture, model, _, photos, lights = built
    i = 5
    light = ",".join(f"{v:.17g}" for v in lights[i])  # camera frame = world here (R = I)
    out = tmp_path / "frames"
    assert main(["render", str(model), "--cameras", str(capture / "cameras.json"), "--index", str(i),
                 f"--light={light}", "--technique", "software-tetra", "-o", str(out)]) == 0
    frame = read_image(out / f"img{i:02d}.png")[..., :3]
    assert psnr(frame, photos[i], np.ones((SIZE, SIZE), bool)) > 30  # a training light


def test_the_normals_are_written_as_a_16_bit_png(built):
    _, _, _, normals, _, _ = built
    header = normals.read_bytes()[:26]
    assert header[12:16] == b"IHDR" and header[24] == 16 and header[25] == 2  # 16 bits a channel, RGB
    n, valid = read_normal_png(normals)
    assert valid.mean() > 0.9 and np.allclose(np.linalg.norm(n[valid], axis=1), 1, atol=0.01)
    assert (n[valid][:, 2] > 0.5).all()  # facing the camera (surface frame z)


@pytest.mark.parametrize(("case", "field"), [("png", "--normal-png"), ("few", "images"), ("mask", "mask"),
                                            ("glb", "-o")])
def test_bad_input_gives_one_line_and_no_output(tmp_path, capsys, case, field):
    photos, lights = relief_capture(count=8, size=16)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    out, extra = tmp_path / "m.glb", []
    if case == "png":
        extra = ["--normal-png", str(tmp_path / "n.tif")]
    elif case == "few":
        names = [f"img{i:02d}.png" for i in range(2, 8)]
        for name in names:
            (capture / "images" / name).unlink()
        for file in ("cameras.json", "lights.json"):
            entries = json.loads((capture / file).read_text())
            (capture / file).write_text(json.dumps([e for e in entries if e["file"] not in names]))
    elif case == "mask":
        (capture / "masks").mkdir()
        for i in range(8):
            write_png(capture / "masks" / f"img{i:02d}.png", np.zeros((16, 16), np.uint8))
    else:
        out = tmp_path / "m.ply"
    assert main(["relief", "build", str(capture), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and not out.exists()


def test_relight_render_draws_a_relief_as_render_does_through_the_capture_camera(built, tmp_path):
    _, capture, model, _, _, lights = built
    i = 7
    light = ",".join(f"{v:.17g}" for v in lights[i])
    assert main(["relight", "render", str(model), f"--light={light}", "-o", str(tmp_path / "relit.png")]) == 0
    assert main(["render", str(model), "--cameras", str(capture / "cameras.json"), "--index", str(i),
                 f"--light={light}", "--technique", "software-tetra", "-o", str(tmp_path / "frames")]) == 0
    a, b = read_image(tmp_path / "relit.png")[..., :3], read_image(tmp_path / "frames" / f"img{i:02d}.png")[..., :3]
    assert psnr(a, b, np.ones((SIZE, SIZE), bool)) >= 50


def test_planar_refuses_a_relief_in_one_line_naming_the_model_and_its_base(built, tmp_path, capsys):
    """What ``strata relief build`` writes is projective (a grid base, its normals converging on the capture's
    camera): the single-rectangle ``planar`` caster cannot draw it, and says so before drawing anything."""
    _, capture, model, _, _, _ = built
    stored = read_any_glb(model)
    assert len(stored.model.base.faces) > 2
    out = tmp_path / "frames"
    capsys.readouterr()
    assert main(["render", str(model), "--cameras", str(capture / "cameras.json"), "--index", "0",
                 "--technique", "planar", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(model) in err[0] and ": base: --technique planar" in err[0], err
    assert "tetra or software-tetra" in err[0] and not out.exists()


@pytest.mark.gpu
def test_tetra_draws_the_relief_as_software_tetra_does(built, tmp_path):
    _, capture, model, _, _, lights = built
    light = ",".join(f"{v:.17g}" for v in lights[3])
    frames = {}
    for technique in ("tetra", "software-tetra"):
        out = tmp_path / technique
        assert main(["render", str(model), "--cameras", str(capture / "cameras.json"), "--index", "3",
                     f"--light={light}", "--technique", technique, "-o", str(out)]) == 0
        frames[technique] = read_image(out / "img03.png")[..., :3]
    assert psnr(frames["tetra"], frames["software-tetra"], np.ones((SIZE, SIZE), bool)) >= 50
