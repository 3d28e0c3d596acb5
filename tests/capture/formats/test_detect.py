"""Layout auto-detection: each layout by its camera file, in a fixed order, and a clear error otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from strata.capture.formats import detect_layout, load_capture
from strata.core.errors import InputError
from strata.core.images import write_png

ONE_FRAME = {"camera_angle_x": 0.8, "frames": [{"file_path": "a.png", "transform_matrix": np.eye(4).tolist()}]}


def _image(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, np.zeros((4, 6, 3), dtype=np.uint8))


def make(folder: Path, layout: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if layout == "native":
        _image(folder / "images" / "a.png")
        entry = {"file": "a.png", "K": [[5, 0, 2.5], [0, 5, 1.5], [0, 0, 1]], "R": np.eye(3).tolist(),
                 "t": [0, 0, 1], "width": 6, "height": 4}
        (folder / "cameras.json").write_text(json.dumps([entry]))
    elif layout == "nerf":
        _image(folder / "a.png")
        (folder / "transforms.json").write_text(json.dumps(ONE_FRAME))
    elif layout == "colmap":
        _image(folder / "images" / "a.png")
        (folder / "sparse" / "0").mkdir(parents=True)
        (folder / "sparse" / "0" / "cameras.txt").write_text("1 PINHOLE 6 4 5 5 3 2\n")
        (folder / "sparse" / "0" / "images.txt").write_text("1 1 0 0 0 0 0 1 1 a.png\n\n")
    else:
        _image(folder / "a.png")
        (folder / "x_par.txt").write_text("1\na.png 5 0 2.5 0 5 1.5 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n")
    return folder


@pytest.mark.parametrize("layout", ["native", "nerf", "colmap", "middlebury"])
def test_each_layout_is_detected_and_loaded(tmp_path: Path, layout: str) -> None:
    folder = make(tmp_path / layout, layout)
    assert detect_layout(folder) == layout
    capture = load_capture(folder)
    assert len(capture) == 1 and capture.cameras[0].name == "a.png"
    assert (capture.cameras[0].width, capture.cameras[0].height) == (6, 4)


def test_nerfstudio_folder_with_colmap_model_reads_as_nerf(tmp_path: Path) -> None:
    folder = make(tmp_path / "ns", "colmap")
    make(folder, "nerf")
    assert detect_layout(folder) == "nerf"


def test_camera_files_may_be_given(tmp_path: Path) -> None:
    nerf = make(tmp_path / "nerf", "nerf")
    (nerf / "transforms.json").rename(nerf / "transforms_test.json")
    (nerf / "transforms_val.json").write_text("{}")
    assert detect_layout(nerf / "transforms_test.json") == "nerf"
    assert len(load_capture(nerf / "transforms_test.json")) == 1
    mb = make(tmp_path / "mb", "middlebury")
    assert detect_layout(mb / "x_par.txt") == "middlebury"
    with pytest.raises(InputError) as err:
        detect_layout(mb / "a.png")
    assert (err.value.source, err.value.field) == (str(mb / "a.png"), "layout")


def test_unknown_layout_names_what_was_looked_for(tmp_path: Path) -> None:
    _image(tmp_path / "photos" / "a.png")
    with pytest.raises(InputError) as err:
        load_capture(tmp_path / "photos")
    assert (err.value.source, err.value.field) == (str(tmp_path / "photos"), "layout")
    for expected in ("cameras.json", "transforms*.json", "cameras.txt", "images.txt", "sparse/0", "_par.txt"):
        assert expected in err.value.message
    with pytest.raises(InputError) as err:
        detect_layout(tmp_path / "absent")
    assert err.value.field == "path"


def test_binary_colmap_model_says_how_to_convert(tmp_path: Path) -> None:
    (tmp_path / "sparse" / "0").mkdir(parents=True)
    (tmp_path / "sparse" / "0" / "cameras.bin").write_bytes(b"\0")
    with pytest.raises(InputError, match="model_converter") as err:
        detect_layout(tmp_path)
    assert err.value.field == "layout"


def test_real_data_sets(lego_dir: Path, dino_dir: Path) -> None:
    assert detect_layout(lego_dir) == "nerf"
    assert detect_layout(dino_dir) == "middlebury"
