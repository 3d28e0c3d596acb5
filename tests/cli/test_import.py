"""``strata import``: converts any layout to a native folder, prints one summary line, and on bad input
prints exactly one error line naming the file and field, exits non-zero and leaves no output behind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from strata.capture.formats.native import read_native
from strata.cli import main
from strata.core.images import write_png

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
