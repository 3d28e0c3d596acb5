"""``strata relight build --dome-radius``: photos lit by a near dome's point lights give a model of distant lights
(issue 13, part 4; :mod:`strata.model.near_lights`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from strata.cli import main
from strata.core.colour import linear_to_srgb8
from strata.core.images import read_image
from strata.eval.relight import psnr
from strata.exchange.model_file import read_any_glb
from strata.model.near_lights import dome_positions
from strata.synthetic.light_stage import light_directions, render_light_stage, scene_layout
from tests.fixtures.lit_captures import write_lit_capture

SIZE = (128, 96)
RADIUS = 1.25  # the dome's radius in relief widths (the relief crop's longer side is the quad's unit)
SURFACE_TO_CAMERA = np.array([1.0, -1.0, -1.0])


def _crop(image: np.ndarray) -> np.ndarray:
    c0, r0, c1, r1 = scene_layout(*SIZE)["relief"]
    return image[r0:r1, c0:c1]


@pytest.fixture(scope="module")
def near_capture(tmp_path_factory):
    """The light stage's relief under 30 point lights on a dome (the capture), and 8 held-out distant lights."""
    root = tmp_path_factory.mktemp("near")
    train, test = light_directions(30, 8)
    photos = [linear_to_srgb8(_crop(render_light_stage(p, SIZE, point_light=True)))
              for p in dome_positions(train, RADIUS)]
    write_lit_capture(root / "capture", photos, train * SURFACE_TO_CAMERA)
    held = [linear_to_srgb8(_crop(render_light_stage(d, SIZE))) for d in test]
    return root, test, held


def _held_out_psnr(root, model, test, held) -> float:
    scores = []
    for j, d in enumerate(test):
        out = root / f"{model.stem}_{j}.png"
        light = ",".join(f"{v:.17g}" for v in d * SURFACE_TO_CAMERA)
        assert main(["relight", "render", str(model), f"--light={light}", "-o", str(out)]) == 0
        scores.append(psnr(read_image(out)[..., :3], held[j], np.ones(held[j].shape[:2], dtype=bool)))
    return float(np.mean(scores))


def test_a_near_dome_corrected_per_pixel_relights_distant_lights_better(near_capture, capsys):
    root, test, held = near_capture
    capture = root / "capture"
    assert main(["relight", "build", str(capture), "-o", str(root / "raw.glb")]) == 0
    # the relief crop is 72 × 90 pixels; say a pixel is a millimetre: the dome's radius is 1.25 × 90 mm
    assert main(["relight", "build", str(capture), "-o", str(root / "near.glb"), "--dome-radius", "112.5",
                 "--image-width", "72"]) == 0
    out = capsys.readouterr().out
    assert "near lights: a dome of radius 112.5 (image width 72)" in out
    raw, near = _held_out_psnr(root, root / "raw.glb", test, held), _held_out_psnr(root, root / "near.glb", test, held)
    print(f"held-out distant lights: raw {raw:.2f} dB, corrected {near:.2f} dB")
    assert near > raw + 5  # measured: raw 19.0, corrected 27.6 dB
    record = read_any_glb(root / "near.glb").model.fit["nearLights"]
    assert record["domeRadius"] == pytest.approx(RADIUS) and record["falloff"] is True


@pytest.mark.parametrize(("extra", "field"), [
    (["--dome-radius", "0"], "dome_radius"), (["--dome-radius", "nan"], "dome_radius"),
    (["--dome-radius", "2", "--image-width", "-3"], "image_width"), (["--image-width", "3"], "image_width"),
])
def test_bad_dome_options_give_one_line_and_no_model(near_capture, tmp_path, capsys, extra, field):
    root, _, _ = near_capture
    out = tmp_path / "m.glb"
    assert main(["relight", "build", str(root / "capture"), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and not out.exists()


def test_a_dome_smaller_than_the_photo_is_refused(tmp_path, capsys):
    """A dome must span the object: a radius below the photo's half-diagonal is a mistake (a unit mixed up)."""
    train, _ = light_directions(12, 1)
    photos = [linear_to_srgb8(_crop(render_light_stage(d, SIZE))) for d in train]
    capture = write_lit_capture(tmp_path / "cap", photos, train * SURFACE_TO_CAMERA)
    entries = json.loads((capture / "lights.json").read_text())
    assert len(entries) == 12
    out = tmp_path / "m.glb"
    assert main(["relight", "build", str(capture), "-o", str(out), "--dome-radius", "0.05"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not reach over the photographed area" in err[0] and not out.exists()
