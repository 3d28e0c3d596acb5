"""``strata segment``: masks from background rectangles or alpha, and one-line errors that leave nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strata.cli import main
from strata.core.images import list_images, read_image, read_mask, write_png

H, W = 48, 64


def _photo(seed: int, with_object: bool = True, alpha: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.clip(np.rint(np.array([40.0, 90.0, 140.0]) + rng.normal(0.0, 4.0, (H, W, 3))), 0, 255)
    if with_object:
        image[12:36, 20:20 + 16 + 4 * seed] = (200, 170, 60)
    image = image.astype(np.uint8)
    if alpha:
        a = np.zeros((H, W, 1), np.uint8)
        a[12:36, 20:44] = 255 if with_object else 0
        image = np.concatenate([image, a], axis=2)
    return image


def _folder(root: Path, objects=(True, True, True), alpha: bool = False) -> Path:
    folder = root / "photos"
    folder.mkdir()
    for i, has_object in enumerate(objects):
        write_png(folder / f"view{i}.png", _photo(i, has_object, alpha))
    return folder


def test_writes_one_mask_per_image(tmp_path, capsys):
    photos = _folder(tmp_path)
    out = tmp_path / "masks"
    assert main(["segment", str(photos), "--background", "0,0,16,10", "--background", "50,40,64,48@view2.png",
                 "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".strata-output.json", "view0.png", "view1.png", "view2.png"]
    for i in range(3):
        expected = np.zeros((H, W), bool)
        expected[12:36, 20:20 + 16 + 4 * i] = True
        assert (read_mask(out / f"view{i}.png") == expected).mean() > 0.99
        assert set(np.unique(read_image(out / f"view{i}.png"))) <= {0, 255}
    line = capsys.readouterr().out.strip()
    assert "3 images" in line and "mean object fraction" in line and "\n" not in line


def test_alpha_masks_and_overwrite(tmp_path):
    photos = _folder(tmp_path, alpha=True)
    out = tmp_path / "masks"
    assert main(["segment", str(photos), "--alpha", "-o", str(out)]) == 0
    assert read_mask(out / "view1.png")[12:36, 20:44].all()
    assert main(["segment", str(photos), "--alpha", "-o", str(out)]) == 2  # exists, no --overwrite
    assert main(["segment", str(photos), "--background", "0,0,16,10@view1", "--overwrite", "-o", str(out)]) == 0
    assert main(["segment", str(photos), "--alpha", "--force", "-o", str(out)]) == 0  # the old spelling


def test_middlebury_capture(dino_dir, tmp_path):
    out = tmp_path / "masks"
    assert main(["segment", str(dino_dir), "--background", "540,380,640,480", "--background",
                 "0,0,120,480@dinoSR0006.png", "--background", "240,60,300,120@dinoSR0006",
                 "--background", "0,0,100,480@dinoSR0016.png", "--tau", "15", "--close", "7", "--grow", "3",
                 "-o", str(out)]) == 0
    assert [p.stem for p in list_images(out)] == [p.stem for p in list_images(dino_dir)]
    assert 0.2 < read_mask(out / "dinoSR0001.png").mean() < 0.6


@pytest.mark.parametrize("extra, objects, alpha, expect", [
    (["--background", "0,0,16"], None, False, "--background: rectangle"),
    (["--background", "a,b,c,d"], None, False, "--background: rectangle"),
    (["--background", "50,40,65,48"], None, False, "view0.png: background rectangle"),
    (["--background", "0,0,3,3@view1.png"], None, False, "view1.png: background rectangle"),
    (["--background", "0,0,16,10@nope.png"], None, False, "--background: IMAGE"),
    (["--background", "0,0,16,10"], (True, False, True), False, "view1.png: mask"),
    (["--background", "0,0,16,10", "--tau", "1e6"], None, False, "τ = 1e+06 may be too high"),
    (["--alpha"], None, False, "view0.png: alpha"),
    (["--alpha"], (True, False, True), True, "view1.png: mask"),
])
def test_bad_input_leaves_nothing(tmp_path, capsys, extra, objects, alpha, expect):
    photos = _folder(tmp_path, objects or (True, True, True), alpha)
    out = tmp_path / "masks"
    assert main(["segment", str(photos), *extra, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("strata segment: error: ") and "\n" not in err
    assert expect in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]  # no temporary folder either


def test_refuses_to_write_over_the_images(tmp_path, capsys):
    photos = _folder(tmp_path)
    assert main(["segment", str(photos), "--background", "0,0,16,10", "--overwrite", "-o", str(photos)]) == 2
    assert "is the input" in capsys.readouterr().err
    assert len(list_images(photos)) == 3


def test_not_a_capture(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["segment", str(tmp_path / "empty"), "--alpha", "-o", str(tmp_path / "masks")]) == 2
    assert "not a capture folder" in capsys.readouterr().err


@pytest.mark.parametrize("option", [["--tau", "-1"], ["--tau", "x"], ["--close", "-2"]])
def test_bad_option_values(tmp_path, option):
    with pytest.raises(SystemExit) as exc:
        main(["segment", str(tmp_path), "--alpha", *option, "-o", str(tmp_path / "masks")])
    assert exc.value.code == 2
    assert not (tmp_path / "masks").exists()


def test_keep_all_regions(tmp_path):
    photos = _folder(tmp_path, objects=(False,))
    image = read_image(photos / "view0.png").copy()
    image[5:15, 5:15] = (200, 170, 60)
    image[30:44, 40:60] = (200, 170, 60)
    write_png(photos / "view0.png", image)
    assert main(["segment", str(photos), "--background", "20,20,36,30", "-o", str(tmp_path / "one")]) == 0
    assert main(["segment", str(photos), "--background", "20,20,36,30", "--keep", "0",
                 "-o", str(tmp_path / "all")]) == 0
    one, both = read_mask(tmp_path / "one" / "view0.png"), read_mask(tmp_path / "all" / "view0.png")
    assert one[31:43, 41:59].all() and not one[5:15, 5:15].any()  # interiors: the opening rounds corners
    assert both[31:43, 41:59].all() and both[6:14, 6:14].all()


@pytest.mark.parametrize(("option", "field"), [(["--grow", "-100000"], "grow"), (["--grow", "201"], "grow"),
                                               (["--close", "100000"], "close_radius")])
def test_morphology_radii_are_bounded(tmp_path, run_bad, option, field):
    photos = _folder(tmp_path)
    out = tmp_path / "masks"
    line = run_bad(["segment", str(photos), "--background", "0,0,16,10", *option, "-o", str(out)], out)
    assert f"segment: {field}: {option[1]} pixels is beyond the ±200 a morphology radius may have" in line
