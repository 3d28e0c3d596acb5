"""RTI captures (photos + one ``.lp``): the light file's axes and rules, bad input in one line naming the line and
field, the horizon rule (also for native lights.json), ``relight build --lights``, and SynthRTI end to end."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from fixtures.lit_captures import relief_capture

from strata.capture.formats import detect_layout, load_capture
from strata.capture.formats.native import HorizonWarning, read_lights, read_native
from strata.capture.formats.rti import (
    LP_TO_CAMERA,
    MatchedByOrderWarning,
    match_lights,
    read_light_file,
    read_photo_folder,
    read_rti,
)
from strata.cli import main
from strata.core.errors import InputError
from strata.core.images import write_png

SURFACE = np.array([[0.3, 0.4, 0.866], [-0.5, 0.1, 0.86], [0.0, -0.6, 0.8], [0.7, 0.0, 0.714]])


def rti_folder(folder: Path, lines: list[str] | None = None, n: int = 4, size=(7, 5),
               header: str | None = None) -> Path:
    """``n`` photos ``img<i>.png`` and ``dirs.lp`` (``lines`` replace its entries; ``header`` its count line)."""
    folder.mkdir(parents=True)
    for i in range(n):
        write_png(folder / f"img{i}.png", np.full((size[1], size[0], 3), 30 + 40 * i, dtype=np.uint8))
    if lines is None:
        lines = [f"img{i}.png {x:.4f} {y:.4f} {z:.4f}" for i, (x, y, z) in enumerate(SURFACE[:n])]
    (folder / "dirs.lp").write_text("\n".join([str(n) if header is None else header, *lines]) + "\n")
    return folder


def test_an_lp_folder_is_a_capture_with_the_lights_in_camera_coordinates(tmp_path):
    folder = rti_folder(tmp_path / "dome")
    assert detect_layout(folder) == "rti" and detect_layout(folder / "dirs.lp") == "rti"
    capture = load_capture(folder)
    assert [p.name for p in capture.images] == ["img0.png", "img1.png", "img2.png", "img3.png"]
    assert capture.masks is None and capture.source == str(folder / "dirs.lp")
    expected = SURFACE / np.linalg.norm(SURFACE, axis=1, keepdims=True) * [1.0, -1.0, -1.0]  # normalized, y and z
    np.testing.assert_allclose([light.direction for light in capture.lights], expected, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm([light.direction for light in capture.lights], axis=1), 1.0)
    cam = capture.cameras[0]  # the documented default: identity pose, f = width, centre ((W-1)/2, (H-1)/2)
    np.testing.assert_array_equal(cam.K, [[7, 0, 3], [0, 7, 2], [0, 0, 1]])
    np.testing.assert_array_equal(cam.R, np.eye(3))
    assert (cam.width, cam.height) == (7, 5) and len(load_capture(folder / "dirs.lp")) == 4


def test_lp_names_may_be_paths_have_spaces_and_the_file_crlf_and_blank_lines(tmp_path):
    folder = rti_folder(tmp_path / "d", n=3, lines=[])
    (folder / "img 2.png").write_bytes((folder / "img2.png").read_bytes())
    (folder / "img2.png").unlink()
    (folder / "dirs.lp").write_bytes(b"3\r\n\r\nC:\\Users\\me\\dome\\img0.png 0.3 0.4 0.866\r\n"
                                     b"/home/me/img1.png -0.5 0.1 0.86\r\nimg 2.png 0 0 1\r\n\r\n")
    capture = read_rti(folder)
    assert [p.name for p in capture.images] == ["img0.png", "img1.png", "img 2.png"]
    np.testing.assert_allclose(capture.lights[2].direction, [0, 0, -1])


def test_a_ground_truth_normal_map_beside_the_photos_is_not_a_photo(tmp_path):
    folder = rti_folder(tmp_path / "d")
    write_png(folder / "normals.png", np.full((5, 7, 3), 128, dtype=np.uint8))
    assert len(read_rti(folder)) == 4


def lp_case(tmp_path: Path, case: str) -> tuple[Path, str, str]:
    """A folder with one fault: (folder, the error's field, a word of its message)."""
    good = [f"img{i}.png {x:.4f} {y:.4f} {z:.4f}" for i, (x, y, z) in enumerate(SURFACE)]
    faults = {  # case: (entries, count line, field, message word); line numbers count the count line
        "missing photo": ([*good[:3], "gone.png 0 0 1"], None, "line 5 (gone.png).name", "no such photo"),
        "count too high": (good, "5", "line 1 (count)", "says 5 lights but 4 lines follow"),
        "count too low": (good, "3", "line 1 (count)", "says 3 lights but 4"),
        "count not a number": (good, "four", "line 1 (count)", "number of lights"),
        "count non-ASCII digits": (good, "٤", "line 1 (count)", "number of lights"),
        "non-numeric x": ([good[0], "img1.png abc 0.1 0.86", *good[2:]], None, "line 3 (img1.png).x", "a number"),
        "comma decimal": ([good[0], "img1.png -0,5 0.1 0.86", *good[2:]], None, "line 3 (img1.png).x", "a number"),
        "non-ASCII digit": ([good[0], "img1.png ١ 0.1 0.86", *good[2:]], None, "line 3 (img1.png).x", "a number"),
        "NaN y": ([*good[:2], "img2.png 0 nan 0.8", good[3]], None, "line 4 (img2.png).y", "a number"),
        "infinite z": ([*good[:3], "img3.png 0.7 0 1e999"], None, "line 5 (img3.png).z", "finite"),
        "zero length": ([*good[:3], "img3.png 0 0 0"], None, "line 5 (img3.png).direction", "zero length"),
        "too few fields": ([*good[:3], "img3.png 0.7 0.7"], None, "line 5", "name x y z"),
        "named twice": ([*good[:3], "img0.png 0.7 0 0.7"], None, "line 5 (img0.png).name", "named twice"),
        "far below the horizon": ([*good[:3], "img3.png 0.9 0 -0.3"], None, "line 5 (img3.png).z", "below the horizon"),
        "unnamed photo": (good[:3], "3", "lights", "img3.png has no light"),
        "not an image": ([*good[:3], "dirs.lp 0 0 1"], None, "line 5 (dirs.lp).name", "not an image"),
    }
    entries, header, field, word = faults[case]
    return rti_folder(tmp_path / "cap", entries, header=header), field, word


BAD_CASES = ["missing photo", "count too high", "count too low", "count not a number", "count non-ASCII digits",
             "non-numeric x", "comma decimal", "non-ASCII digit", "NaN y", "infinite z", "zero length",
             "too few fields", "named twice", "far below the horizon", "unnamed photo", "not an image"]


@pytest.mark.parametrize("case", BAD_CASES)
def test_a_bad_lp_names_the_file_the_line_and_the_field(tmp_path, case):
    folder, field, word = lp_case(tmp_path, case)
    with pytest.raises(InputError) as info:
        read_rti(folder)
    assert info.value.source == str(folder / "dirs.lp") and info.value.field == field
    assert word in info.value.message and "\n" not in str(info.value)


@pytest.mark.parametrize("case", ["missing photo", "count too high", "NaN y", "zero length", "unnamed photo"])
def test_bad_lp_input_is_one_line_and_exit_2_for_every_command(tmp_path, capsys, case):
    folder, field, _ = lp_case(tmp_path, case)
    for argv in (["relight", "build", str(folder), "-o", str(tmp_path / "m.glb")],
                 ["relight", "eval", str(folder)], ["import", str(folder), "-o", str(tmp_path / "native")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"dirs.lp: {field}:" in err[0], err
    assert not (tmp_path / "m.glb").exists() and not (tmp_path / "native").exists()


def test_an_empty_lp_a_different_photo_size_and_two_lp_files_are_refused(tmp_path):
    folder = rti_folder(tmp_path / "a")
    (folder / "dirs.lp").write_text("\n \n")
    with pytest.raises(InputError, match="empty"):
        read_rti(folder)
    folder = rti_folder(tmp_path / "b")
    write_png(folder / "img2.png", np.zeros((5, 8, 3), dtype=np.uint8))
    with pytest.raises(InputError, match=r"is 8×5 but img0\.png is 7×5") as info:
        read_rti(folder)
    assert info.value.source == str(folder / "img2.png")
    folder = rti_folder(tmp_path / "c")
    (folder / "test.lp").write_text((folder / "dirs.lp").read_text())
    with pytest.raises(InputError, match="2 light files"):
        read_rti(folder)
    assert len(read_rti(folder / "test.lp")) == 4  # naming the one to use


# -- the horizon rule ------------------------------------------------------------------------------------------

def test_lights_on_or_just_below_the_horizon_are_kept_with_one_warning(tmp_path):
    lines = ["img0.png 0.3 0.4 0.866", "img1.png 1 0 0", "img2.png 0.995 0 -0.0999", "img3.png 0 0.99 -0.05"]
    folder = rti_folder(tmp_path / "cap", lines)
    with pytest.warns(HorizonWarning) as record:
        capture = read_rti(folder)
    assert len(record) == 1
    assert "3 lights at or below the horizon (-0.1 ≤ z ≤ 0, z toward the camera) kept" in str(record[0].message)
    assert len(capture) == 4 and capture.lights[2].direction[2] > 0  # camera z = -(file z)


def test_the_cli_prints_the_horizon_warning_once(tmp_path, capsys):
    lines = ["img0.png 0.3 0.4 0.866", "img1.png 1 0 0", "img2.png -0.5 0.1 0.86", "img3.png 0 1 -0.05"]
    folder = rti_folder(tmp_path / "cap", lines, size=(12, 10))
    assert main(["relight", "build", str(folder), "-o", str(tmp_path / "m.glb"), "--basis", "2,1,1"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "horizon" in line]
    assert warned == [f"strata relight: warning: {folder / 'dirs.lp'}: 2 lights at or below the horizon "
                      "(-0.1 ≤ z ≤ 0, z toward the camera) kept: img1.png, img3.png"]


def write_lights_json(path: Path, directions) -> Path:
    path.write_text(json.dumps([{"file": f"img{i}.png", "direction": list(d)} for i, d in enumerate(directions)]))
    return path


def test_native_lights_json_follows_the_same_horizon_rule(tmp_path):
    kept = [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.995, 0.0999]]  # camera frame: z forward, away from the light
    with pytest.warns(HorizonWarning, match=r"2 lights at or below the horizon \(0 ≤ z ≤ 0.1, camera coordinates"):
        lights = read_lights(write_lights_json(tmp_path / "lights.json", kept))
    assert len(lights) == 3
    with pytest.raises(InputError) as info:
        read_lights(write_lights_json(tmp_path / "lights.json", [*kept, [0.0, 0.6, 0.8]]))
    assert info.value.field == "img3.png.direction" and "below the horizon" in info.value.message
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # lights above the horizon: no warning
        read_lights(write_lights_json(tmp_path / "lights.json", [[0.0, 0.6, -0.8]]))


def test_an_rti_capture_imports_to_a_native_folder_with_the_same_lights(tmp_path, capsys):
    folder = rti_folder(tmp_path / "cap")
    assert main(["import", str(folder), "-o", str(tmp_path / "native")]) == 0
    assert "rti" in capsys.readouterr().out
    native, rti = read_native(tmp_path / "native"), read_rti(folder)
    assert [p.name for p in native.images] == [p.name for p in rti.images]
    np.testing.assert_allclose([li.direction for li in native.lights], [li.direction for li in rti.lights],
                               atol=1e-15)  # lights.json's reader normalizes again: an ulp
    np.testing.assert_array_equal(native.cameras[0].K, rti.cameras[0].K)


# -- relight build --lights: a calibrated dome's directions -----------------------------------------------------

def test_light_files_are_matched_to_photos_by_name_or_else_in_order(tmp_path):
    folder = rti_folder(tmp_path / "cap")
    images = read_rti(folder).images
    by_name = read_light_file(folder / "dirs.lp")
    assert [li.file for li in match_lights(images[::-1], by_name, "dirs.lp")] == [p.name for p in images[::-1]]
    dome = tmp_path / "dome.lp"
    dome.write_text("4\n" + "\n".join(f"C:\\dome\\sphere_{i:03d}.jpg {x} {y} {z}" for i, (x, y, z) in
                                      enumerate(SURFACE)) + "\n")
    with pytest.warns(MatchedByOrderWarning, match="sphere_000.jpg → img0.png"):
        matched = match_lights(images, read_light_file(dome), dome)
    np.testing.assert_allclose([li.direction for li in matched], [li.direction for li in by_name])
    with pytest.raises(InputError, match="cannot be paired in order"):
        match_lights(images[:3], read_light_file(dome), dome)
    with pytest.raises(InputError, match=r"no light for img3\.png"):
        match_lights(images, by_name[:3], "dirs.lp")
    with pytest.raises(InputError, match=r"a \.lp light file or a lights\.json"):
        read_light_file(folder / "img0.png")


def test_photos_natural_order(tmp_path):
    for name in ("p10.png", "p2.png", "p1.png", "normals.png"):
        write_png(tmp_path / name, np.zeros((4, 4, 3), dtype=np.uint8))
    assert [p.name for p in read_photo_folder(tmp_path).images] == ["p1.png", "p2.png", "p10.png"]


def test_relight_build_takes_a_domes_lights_for_a_folder_without_any(tmp_path, capsys):
    photos, lights = relief_capture(count=8, size=16)
    plain = tmp_path / "photos"
    plain.mkdir()
    for i, p in enumerate(photos):
        write_png(plain / f"obj_{i + 1}.png", p)
    surface = lights @ LP_TO_CAMERA  # the camera-frame directions back in the .lp's frame (the map is its inverse)
    dome = tmp_path / "dome.lp"
    dome.write_text(f"{len(photos)}\n" + "\n".join(f"sphere{i:02d}.jpg {x:.5f} {y:.5f} {z:.5f}"
                                                   for i, (x, y, z) in enumerate(surface)) + "\n")
    assert main(["relight", "build", str(plain), "-o", str(tmp_path / "m.glb"), "--lights", str(dome),
                 "--basis", "3,1,1"]) == 0
    err = capsys.readouterr().err
    assert "paired with the photos in order" in err and (tmp_path / "m.glb").is_file()
    assert main(["relight", "build", str(plain), "-o", str(tmp_path / "n.glb")]) == 2  # no lights anywhere
    assert "not a capture folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # one source of lights at a time
        main(["relight", "build", str(plain), "-o", str(tmp_path / "n.glb"), "--lights", str(dome),
              "--sphere", "chrome:8,8,4"])
    assert "not allowed with argument" in capsys.readouterr().err
    named = write_lights_json(tmp_path / "lights.json", [[0, 0, -1]] * 3)  # names img0..img2, not obj_*
    assert main(["relight", "build", str(plain), "-o", str(tmp_path / "n.glb"), "--lights", str(named)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be paired in order" in err[0] and not (tmp_path / "n.glb").exists()


# -- SynthRTI ---------------------------------------------------------------------------------------------------

def test_synthrti_dome_reads_with_its_lights_in_the_rti_axes(synthrti_dir):
    """Photometric stereo from the photos and the .lp's lights (taken back to x right, y up, z toward the camera)
    agrees with the set's ground-truth normal map in x and in y: the axes of the .lp are those we read."""
    from strata.capture.light_estimation import luminance
    from strata.core.images import read_image

    dome = synthrti_dir / "material1" / "Dome"
    capture = load_capture(dome)
    assert len(capture) == 49 and capture.lights[0].file == "image01.jpg"
    np.testing.assert_allclose(capture.lights[0].direction, np.array([0.3368, -0.9254, -0.1736]) / 0.99999, atol=1e-4)
    surface = np.array([light.direction for light in capture.lights]) @ LP_TO_CAMERA
    photos = np.stack([luminance(capture.image(i)).ravel() for i in range(len(capture))])
    b, *_ = np.linalg.lstsq(surface, photos, rcond=None)
    normals = (b / np.linalg.norm(b, axis=0)).T
    truth = read_image(dome / "normals.png")[..., :3].reshape(-1, 3) / 255.0 * 2 - 1
    for axis in (0, 1):  # measured: 0.62 (x), 0.58 (y); a flipped axis would correlate negatively
        assert np.corrcoef(normals[:, axis], truth[:, axis])[0, 1] > 0.4


def test_synthrti_build(synthrti_dir, tmp_path, capsys):
    dome = synthrti_dir / "material1" / "Dome"
    assert main(["relight", "build", str(dome), "-o", str(tmp_path / "m.glb")]) == 0  # about 2 s
    assert "49 images" in capsys.readouterr().out and (tmp_path / "m.glb").stat().st_size > 10_000


@pytest.mark.slow
def test_synthrti_eval(synthrti_dir, tmp_path):
    dome = synthrti_dir / "material1" / "Dome"
    assert main(["relight", "eval", str(dome), "--holdout", "25", "-o", str(tmp_path / "eval")]) == 0  # about 20 s
    rows = {r["method"]: r for r in json.loads((tmp_path / "eval" / "relight_eval.json").read_text())}
    assert rows["DT auto ≤9"]["psnr"] > rows["PTM (LRGB)"]["psnr"] + 10  # measured 52.4 dB against 33.8
