"""Issue 20: a relightable model stands in its capture's world, and a light means one direction everywhere.

``strata relight render MODEL --light l_c`` (capture camera frame) and ``strata render MODEL --cameras
CAPTURE/cameras.json --light Rᵀ l_c`` (world) must draw the same picture, and both must look like the photo
taken under that light (docs/conventions.md, "Lights")."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.cli import main
from strata.core.camera import Camera
from strata.core.images import read_image
from strata.eval.relight import psnr
from strata.exchange.model_file import read_any_glb, write_model_glb
from tests.fixtures.lit_captures import relief_capture, write_lit_capture

SIZE = 32
HELD_OUT = (3, 9)
# A camera far from the identity: turned, moved (the world origin 3 units in front), non-square pixels and an
# off-centre principal point, so every term of the conversion is exercised.
CAMERA = Camera(np.array([[41.0, 0.0, 14.2], [0.0, 37.0, 17.1], [0.0, 0.0, 1.0]]),
                Rotation.from_euler("xyz", [25, -40, 70], degrees=True).as_matrix(), np.array([0.2, -0.1, 3.0]),
                SIZE, SIZE)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A capture of 14 lit photos seen by CAMERA; the model built from all but HELD_OUT."""
    root = tmp_path_factory.mktemp("frame")
    photos, lights = relief_capture(count=14, size=SIZE)
    keep = [i for i in range(len(photos)) if i not in HELD_OUT]
    write_lit_capture(root / "capture", photos, lights, CAMERA)
    write_lit_capture(root / "train", [photos[i] for i in keep], lights[keep], CAMERA)
    model = root / "model.glb"
    assert main(["relight", "build", str(root / "train"), "-o", str(model), "--basis", "6,3,3"]) == 0
    return root, model, photos, lights


def _mask():
    return np.ones((SIZE, SIZE), dtype=bool)


def _world(light):
    return CAMERA.R.T @ light


def test_relight_render_and_render_through_the_capture_cameras_agree_and_look_like_the_photo(built):
    root, model, photos, lights = built
    for i in HELD_OUT:
        relit, rendered = root / f"relit{i}.png", root / f"rendered{i}"
        light = ",".join(f"{v:.17g}" for v in lights[i])
        world = ",".join(f"{v:.17g}" for v in _world(lights[i]))
        assert main(["relight", "render", str(model), f"--light={light}", "-o", str(relit)]) == 0
        assert main(["render", str(model), "--cameras", str(root / "capture" / "cameras.json"), "--index", str(i),
                     f"--light={world}", "--technique", "software", "-o", str(rendered)]) == 0
        a = read_image(relit)[..., :3]
        b = read_image(rendered / f"img{i:02d}.png")[..., :3]
        assert psnr(a, b, _mask()) >= 50  # the same light through both commands
        photo_a, photo_b = psnr(a, photos[i], _mask()), psnr(b, photos[i], _mask())
        print(f"held-out light {i}: relight render vs render {psnr(a, b, _mask()):.1f} dB; vs the photo "
              f"{photo_a:.2f} / {photo_b:.2f} dB")
        assert photo_a > 25 and abs(photo_a - photo_b) < 0.05  # measured: 27.2 and 52.3 dB, the two images identical


def test_the_model_file_records_the_capture_camera_and_places_the_quad_in_its_image(built):
    _, model, _, _ = built
    stored = read_any_glb(model)
    camera = stored.plane.camera
    np.testing.assert_allclose(camera.K, CAMERA.K, atol=1e-12)
    np.testing.assert_allclose(camera.R, CAMERA.R, atol=1e-9)
    np.testing.assert_allclose(camera.t, CAMERA.t, atol=1e-9)
    assert stored.plane.depth == pytest.approx(3.0) and stored.plane.depth_source == "capture"
    corners = stored.model.mesh.positions.astype(np.float64) @ stored.plane.rotation.T + stored.plane.translation
    uv, depth = CAMERA.project(corners)
    np.testing.assert_allclose(uv, [[-0.5, -0.5], [SIZE - 0.5, -0.5], [SIZE - 0.5, SIZE - 0.5], [-0.5, SIZE - 0.5]],
                               atol=1e-4)  # the quad covers the photo exactly (float32 positions)
    np.testing.assert_allclose(depth, 3.0, rtol=1e-6)


def test_lights_json_and_lp_files_mean_the_same_lights_as_the_light_option(built):
    root, model, _, lights = built
    i = HELD_OUT[0]
    entry = {"file": f"img{i:02d}.png", "direction": lights[i].tolist(), "intensity": 1.0}
    (root / "one.json").write_text(json.dumps([entry]))
    x, y, z = (float(v) for v in lights[i])
    (root / "one.lp").write_text(f"1\nimg{i:02d}.png {x!r} {-y!r} {-z!r}\n")  # .lp: x right, y up, z toward camera
    light = ",".join(f"{v:.17g}" for v in lights[i])
    assert main(["relight", "render", str(model), f"--light={light}", "-o", str(root / "by_option.png")]) == 0
    reference = read_image(root / "by_option.png")[..., :3]
    for name in ("one.json", "one.lp"):
        out = root / f"by_{name.replace('.', '_')}"
        assert main(["relight", "render", str(model), "--lights", str(root / name), "-o", str(out)]) == 0
        assert psnr(read_image(out / f"img{i:02d}.png")[..., :3], reference, _mask()) >= 50


def test_a_file_without_a_recorded_camera_still_renders_as_before(built, tmp_path):
    """Files from before the placement: the unit quad, no camera; relight render infers the camera."""
    _, model, _, lights = built
    from dataclasses import replace

    from strata.model.relightable import image_quad

    stored = read_any_glb(model)
    old = tmp_path / "old.glb"
    write_model_glb(old, replace(stored.model, mesh=image_quad((SIZE, SIZE))))  # the old writer's file
    assert read_any_glb(old).plane.depth_source == "default"
    i = HELD_OUT[1]
    light = ",".join(f"{v:.17g}" for v in lights[i])
    for path, out in ((model, tmp_path / "new.png"), (old, tmp_path / "old.png")):
        assert main(["relight", "render", str(path), f"--light={light}", "-o", str(out)]) == 0
    assert psnr(read_image(tmp_path / "old.png")[..., :3], read_image(tmp_path / "new.png")[..., :3], _mask()) >= 50
    # and strata render sees the old file's world as its inferred camera's: camera frame = world
    assert main(["render", str(old), f"--light={light}", "--technique", "software", "--size", "40x30",
                 "-o", str(tmp_path / "framed")]) == 0


def test_a_capture_whose_cameras_differ_is_refused_with_one_line(tmp_path, capsys):
    photos, lights = relief_capture(count=8, size=16)
    capture = write_lit_capture(tmp_path / "cap", photos, lights)
    cameras = json.loads((capture / "cameras.json").read_text())
    cameras[5]["t"] = [0.0, 0.0, 1.0]
    (capture / "cameras.json").write_text(json.dumps(cameras))
    out = tmp_path / "m.glb"
    assert main(["relight", "build", str(capture), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "img05.png" in err[0] and "one fixed camera" in err[0] and not out.exists()


def test_a_view_dependent_model_is_refused_by_relight_render(built, tmp_path, capsys):
    from dataclasses import replace

    view_model = tmp_path / "view.glb"
    write_model_glb(view_model, replace(read_any_glb(built[1]).model, parameter="view"))
    assert main(["relight", "render", str(view_model), "--light", "0,0,-1", "-o", str(tmp_path / "x.png")]) == 2
    assert "not a relightable model" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
