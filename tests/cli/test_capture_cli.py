"""`strata capture` and `strata eval views` end to end on a small glossy synthetic turntable, and bad input."""

from __future__ import annotations

import argparse
import json
import re
import struct

import numpy as np
import pytest
import trimesh

from strata.capture.formats import load_capture
from strata.cli import main
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import read_image, read_mask, write_png
from strata.eval.relight import psnr
from strata.eval.silhouette import mask_iou
from strata.exchange.gltf_container import read_glb
from strata.exchange.model_file import UNLIT, read_any_glb, read_model_glb, read_model_rotation, write_model_glb
from strata.model import capture_model
from strata.model.displacement_bake import DisplacementMap
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import Scene, SceneObject
from strata.synthetic.turntable import write_synthetic_capture

SIZES = ["--resolution", "64", "--faces", "1500", "--texture", "128"]
# The hull alone: these tests are about the capture system around it; the refinement (on by default) has its own
# tests (tests/model/test_plane_sweep.py, test_depth_fusion.py) and the defaults test below runs it.
SMALL = [*SIZES, "--no-mvs"]


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    return write_synthetic_capture(tmp_path_factory.mktemp("cap") / "capture", views=48, size=(160, 120), gloss=0.6)


@pytest.fixture(scope="module")
def model_file(capture_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "model.glb"
    assert main(["capture", str(capture_dir), "-o", str(out), "--basis", "4,1,1", *SMALL]) == 0
    return out


def test_capture_writes_a_view_dependent_model_and_its_stage_table(model_file):
    model = read_model_glb(model_file)
    assert model.parameter == "view" and model.lut.domain == "sphere" and model.basis_counts == (4, 1, 1)
    assert 1000 < len(model.mesh.faces) <= 1550 and max(model.texture.size) <= 128  # the decimator stops near F
    summary = json.loads(model_file.with_suffix(".json").read_text())
    stages = summary["stages"]
    assert list(stages) == ["hull", "simplify", "offset", "atlas", "warp", "exposure", "texture", "check", "write"]
    assert all(s["seconds"] >= 0 and s["peak_mb"] > 0 for s in stages.values())
    assert summary["peak_mb"] == round(max(s["peak_mb"] for s in stages.values()))
    before, after = stages["offset"]["mismatch"]  # the silhouette offset never fits them worse
    assert 0 <= stages["offset"]["offset"] <= 1 and after <= before
    # the default streams the views, and holds these few stacks in memory
    assert re.fullmatch(r"texture: 48 views × 0\.\d\d M texels in memory \([\d.]+ MiB\), a channel at a time, "
                        r"within --memory 2\.0 GiB",
                        stages["texture"]["split"])


@pytest.fixture(scope="module")
def sixteen_views(tmp_path_factory):
    return write_synthetic_capture(tmp_path_factory.mktemp("cap16") / "capture", views=16, size=(120, 90), gloss=0.6)


def test_the_defaults_work_on_sixteen_views(sixteen_views, tmp_path, run_bad, capsys):
    out = tmp_path / "m.glb"
    assert main(["capture", str(sixteen_views), "-o", str(out), *SIZES]) == 0  # no --basis: it adapts; --mvs on
    # both the hull and the surface stereo refined it are checked against the masks, each view of each stored
    lines = [line.strip() for line in capsys.readouterr().out.splitlines() if "silhouettes" in line]
    assert [line.split(" reprojection")[0] for line in lines] == ["silhouettes: hull", "silhouettes: refined surface"]
    summary = json.loads(out.with_suffix(".json").read_text())
    assert len(summary["hull_reprojection_iou"]) == len(summary["reprojection_iou"]) == 16
    assert min(summary["hull_reprojection_iou"].values()) > 0.9 and min(summary["reprojection_iou"].values()) > 0.9
    assert {"hull check", "check"} <= set(summary["stages"])
    model = read_model_glb(out)
    assert model.basis_counts == (15, 8, 8)  # Y = views − 1, chroma ⌈Y/2⌉
    assert all(ch.factor == 1 for ch in model.texture.channels)  # chroma at the luma's resolution
    luma = model.texture.channels[0].basis
    assert (np.abs(luma).reshape(len(luma), -1).max(axis=1) > 0).all()  # every image carries a direction
    line = run_bad(["capture", str(sixteen_views), "-o", str(tmp_path / "n.glb"), "--basis", "16,4,4", *SMALL])
    assert "--basis: basis: at most 15 basis images from 16 views" in line  # an explicit basis is taken as asked


def test_with_a_recipe_margin_the_refined_surface_is_checked_against_the_object_outline(sixteen_views, tmp_path,
                                                                                        capsys):
    # the threshold recipe's masks are 3 px wider than the object; the refined surface is fitted inside them
    assert main(["capture", str(sixteen_views), "-o", str(tmp_path / "t.glb"), "--threshold", "0.05", *SIZES,
                 "--texture", "256"]) == 0
    lines = [line.strip() for line in capsys.readouterr().out.splitlines() if "silhouettes" in line]
    assert lines[0].startswith("silhouettes: hull reprojection IoU mean")  # the hull: against the masks as given
    assert "refined surface" in lines[1] and "reprojection IoU against the masks less their 3-px margin" in lines[1]
    assert "hull" not in lines[1]


def test_chroma_below_the_floor_keeps_its_mean_alone_and_the_summary_says_so(sixteen_views, tmp_path, capsys,
                                                                             monkeypatch):
    # the synthetic object is coloured (its chroma passes the real floor, above); a floor it cannot pass drops both
    monkeypatch.setattr(capture_model, "CHROMA_FLOOR", 0.99)
    out = tmp_path / "m.glb"
    assert main(["capture", str(sixteen_views), "-o", str(out), *SMALL]) == 0
    assert read_model_glb(out).basis_counts == (15, 0, 0)
    assert "basis 15/0/0 (U and V hardly vary with the view: their mean alone)" in capsys.readouterr().out
    assert main(["capture", str(sixteen_views), "-o", str(out), *SMALL, "--basis", "6,3,3", "--overwrite"]) == 0
    assert read_model_glb(out).basis_counts == (6, 3, 3)  # an explicit basis is taken as asked


def test_unlit_writes_a_material_viewers_draw_unshaded(sixteen_views, tmp_path):
    out = tmp_path / "u.glb"
    assert main(["capture", str(sixteen_views), "-o", str(out), "--unlit", *SMALL]) == 0
    gltf = read_glb(out).root.object()
    assert UNLIT in gltf["extensionsUsed"] and gltf["materials"][0]["extensions"][UNLIT] == {}
    assert read_model_glb(out).basis_counts  # still Strata's model


def test_the_silhouette_offset_can_be_switched_off_or_set(sixteen_views, tmp_path, capsys):
    out = tmp_path / "m.glb"
    assert main(["capture", str(sixteen_views), "-o", str(out), "--offset", "0", *SMALL]) == 0
    stages = json.loads(out.with_suffix(".json").read_text())["stages"]
    assert stages["offset"]["offset"] == 0 and stages["offset"]["mismatch"][0] == stages["offset"]["mismatch"][1]
    for bad in ("-4.5", "5", "nan", "some"):
        with pytest.raises(SystemExit):  # argparse's usage error
            main(["capture", str(sixteen_views), "-o", str(tmp_path / "n.glb"), "--offset", bad])
        assert "--offset: expected auto or grid spacings in -4.0..4.0" in capsys.readouterr().err
    assert not (tmp_path / "n.glb").exists()


def test_a_memory_bound_too_small_for_one_view_is_refused_in_one_line(sixteen_views, tmp_path, run_bad):
    out = tmp_path / "m.glb"
    line = run_bad(["capture", str(sixteen_views), "-o", str(out), "--memory", "100K", *SMALL], out)
    assert line.endswith("--memory: memory: 100.0 KiB cannot hold one view: warping a 120×90 photo needs at least "
                         "506.2 KiB")  # refused before the hull
    line = run_bad(["capture", str(sixteen_views), "-o", str(out), "--memory", "4M", *SMALL], out)
    assert "--memory: memory: 4.0 MiB cannot hold the texture stages for one view" in line  # after the atlas
    with pytest.raises(SystemExit):  # argparse's usage error
        main(["capture", str(sixteen_views), "-o", str(out), "--memory", "lots"])


def test_the_model_stands_up_in_gltf_viewers_and_still_matches_the_photos(capture_dir, model_file, tmp_path):
    model = read_model_glb(model_file)
    rotation = read_model_rotation(model_file)
    np.testing.assert_allclose(rotation @ [0, 0, 1], [0, 1, 0], atol=1e-6)  # the turntable's z up → glTF +Y
    node = json.loads(_json_chunk(model_file))["nodes"][0]
    assert node["extras"]["captureUp"] == [0.0, 0.0, 1.0]
    # a viewer applies the node: trimesh (like three.js) puts the capture's height along Y
    shown = trimesh.load(model_file, force="scene").to_geometry()
    lo, hi = model.mesh.bounds()
    np.testing.assert_allclose(shown.bounds[:, 1], [lo[2], hi[2]], atol=1e-5)
    # smooth normals: unit, outward, the same on both sides of every atlas seam
    normals = model.mesh.normals
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-3)
    p = model.mesh.positions.astype(np.float64)
    face_n = np.cross(*(p[model.mesh.faces[:, k]] - p[model.mesh.faces[:, 0]] for k in (1, 2)))
    assert (np.einsum("ij,ij->i", normals[model.mesh.faces[:, 0]], face_n) > 0).mean() > 0.95
    _, first, weld = np.unique(p, axis=0, return_index=True, return_inverse=True)
    np.testing.assert_allclose(normals, normals[first][weld.reshape(-1)], atol=1e-6)
    # strata's own reader un-applies the rotation: the capture's cameras see the model where the photos saw it
    out = tmp_path / "render"
    assert main(["render", str(model_file), "--cameras", str(capture_dir / "cameras.json"), "--index", "0",
                 "--technique", "software", "-o", str(out)]) == 0
    photo = read_image(capture_dir / "images" / "view_000.png")
    drawn = read_image(out / "view_000.png")
    mask = photo[..., 3] > 0
    assert mask_iou(drawn[..., :3].max(axis=2) > 0, mask) > 0.95  # measured 0.986 (a 64-ray hull)
    assert psnr(drawn[..., :3], photo[..., :3], mask) > 18  # measured 21.0


def test_a_model_without_a_capture_frame_reads_as_before(model_file, tmp_path):
    model = read_model_glb(model_file)
    old = write_model_glb(tmp_path / "old.glb", model)  # no orientation: the node has no rotation
    assert "rotation" not in json.loads(_json_chunk(old))["nodes"][0]
    np.testing.assert_array_equal(read_model_rotation(old), np.eye(3))
    np.testing.assert_array_equal(read_model_glb(old).mesh.positions, model.mesh.positions)


@pytest.mark.parametrize(("rotation", "message"), [([0, 0, 0, 2], r"must be in -1\.\.1, got 2"),
                                                  ([0, 0.5, 0, 0.5], "expected a unit quaternion"),
                                                  ([0, 0, 1], "expected a list of 4")])
def test_a_bad_rotation_is_refused_naming_the_field(model_file, tmp_path, rotation, message):
    doc = json.loads(_json_chunk(model_file))
    doc["nodes"][0]["rotation"] = rotation
    data = model_file.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    bad = tmp_path / "bad.glb"
    bad.write_bytes(struct.pack("<III", 0x46546C67, 2, 20 + len(text) + len(rest)) + struct.pack("<I", len(text))
                    + data[16:20] + text + rest)
    with pytest.raises(InputError, match=message) as err:
        read_model_rotation(bad)
    assert err.value.field.startswith("nodes[0].rotation")


def _json_chunk(path) -> bytes:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return data[20:20 + length]


def test_every_capture_checks_its_silhouettes_and_names_the_views_that_disagree(sixteen_views, tmp_path, capsys):
    assert main(["capture", str(sixteen_views), "-o", str(tmp_path / "good.glb"), *SMALL]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.strip().startswith("silhouettes: hull reprojection IoU mean") for line in lines)
    good = json.loads((tmp_path / "good.json").read_text())["reprojection_iou"]
    assert len(good) == 16 and min(good.values()) > 0.9  # exact masks: the hull reproduces every one
    # one mask gets a blob the object does not have: no other view carves it away, so only that view disagrees
    masks = tmp_path / "masks"
    masks.mkdir()
    for path in sorted((sixteen_views / "masks").iterdir()):
        m = read_mask(path)
        if path.name == "view_005.png":
            m[:30, :40] = True
        write_png(masks / path.name, m)
    assert main(["capture", str(sixteen_views), "--masks", str(masks), "-o", str(tmp_path / "bad.glb"), *SMALL]) == 0
    check = [line.strip() for line in capsys.readouterr().out.splitlines() if "silhouettes" in line]
    assert len(check) == 1 and check[0].startswith("silhouettes disagree: the hull's reprojection IoU is below 0.9 "
                                                   "in 1 of 16 views (view_005.png 0.")
    bad = json.loads((tmp_path / "bad.json").read_text())["reprojection_iou"]
    assert bad["view_005.png"] < 0.9 and min(v for k, v in bad.items() if k != "view_005.png") > 0.9


def test_held_out_views_dt_beats_flat_on_a_glossy_object(capture_dir, tmp_path):
    out = tmp_path / "eval"
    # 42 views build, 6 are held out; measured: DT 16/4/4 +0.95 dB over flat, VDTM +1.4 dB at 25× DT's bytes
    assert main(["eval", "views", str(capture_dir), "--holdout", "6", "--folds", "1", "--bases",
                 "4,1,1:16,4,4:16,4,4/2", "-o", str(out), "--resolution", "96", "--faces", "3000", "--texture", "256",
                 "--no-mvs"]) == 0
    rows = {r["method"]: r for r in json.loads((out / "views_eval.json").read_text())}
    assert set(rows) == {"DT 4/1/1", "DT 16/4/4", "DT 16/4/4 chroma/2", "flat", "VDTM"} and rows["flat"]["views"] == 6
    assert rows["DT 16/4/4"]["psnr"] > rows["flat"]["psnr"] + 0.5
    # chroma at half the resolution: a quarter of the U and V planes' bytes
    full, half = rows["DT 16/4/4"]["bytes"], rows["DT 16/4/4 chroma/2"]["bytes"]
    assert 0.5 * full < half < 0.8 * full
    assert rows["VDTM"]["psnr"] > rows["flat"]["psnr"] and rows["VDTM"]["bytes"] > 5 * rows["DT 16/4/4"]["bytes"]
    assert rows["flat"]["psnr"] > 20
    assert (out / "views_eval.png").is_file() and (out / "views_pictures.png").is_file()


def test_masks_that_give_an_empty_hull(capture_dir, tmp_path, run_bad):
    masks = tmp_path / "masks"
    masks.mkdir()
    for k, name in enumerate(sorted(p.name for p in (capture_dir / "images").iterdir())):
        m = np.zeros((120, 160), bool)
        m[5:15, (k * 9) % 140:(k * 9) % 140 + 10] = True  # a small patch that moves from view to view
        write_png(masks / name, m)
    out = tmp_path / "m.glb"
    line = run_bad(["capture", str(capture_dir), "--masks", str(masks), "-o", str(out), *SMALL], out)
    assert "silhouettes" in line or "bounding box" in line


def test_an_atlas_that_cannot_fit_the_texture(capture_dir, tmp_path, run_bad):
    out = tmp_path / "m.glb"
    line = run_bad(["capture", str(capture_dir), "-o", str(out), *SMALL, "--texture", "16"], out)
    assert line.startswith("strata capture: error: --texture: texture: the atlas") and "charts" in line
    assert "raise --texture or lower --faces" in line and "--resolution" not in line


def test_a_view_that_sees_none_of_the_mesh(capture_dir, model_file, tmp_path, run_bad):
    model = read_model_glb(model_file)
    shifted = tmp_path / "elsewhere.glb"
    mesh = model.mesh
    far = type(mesh)(mesh.positions + np.float32([0, 0, 50]), mesh.faces, mesh.uvs, mesh.normals)
    write_model_glb(shifted, type(model)(far, model.texture, model.lut, model.parameter))
    test = tmp_path / "test.json"
    test.write_text(json.dumps([json.loads((capture_dir / "cameras.json").read_text())[0]]))
    out = tmp_path / "eval"
    line = run_bad(["eval", "views", str(capture_dir), str(shifted), "--test", str(test), "-o", str(out)],
                   out)
    assert "visibility: this view sees none of the mesh" in line


@pytest.mark.parametrize(("options", "expect"), [
    (["--holdout", "6", "--folds", "0"], "--folds: folds: must be in 1..8, got 0"),
    (["--holdout", "6", "--folds", "-2"], "--folds: folds: must be in 1..8, got -2"),
    (["--holdout", "6", "--folds", "99"], "--folds: folds: must be in 1..8, got 99"),
])
def test_eval_folds_is_checked(capture_dir, tmp_path, run_bad, options, expect):
    out = tmp_path / "eval"
    assert run_bad(["eval", "views", str(capture_dir), *options, "-o", str(out)], out).endswith(expect)


def test_meso_writes_a_three_tier_model_that_reproduces_the_photos(capture_dir, tmp_path):
    out = tmp_path / "meso.glb"
    assert main(["capture", str(capture_dir), "-o", str(out), "--basis", "4,1,1", *SMALL, "--faces", "400",
                 "--meso"]) == 0
    stored = read_any_glb(out)
    dmap, appearance = stored.model, stored.appearance
    assert isinstance(dmap, DisplacementMap) and appearance is not None and appearance.parameter == "view"
    assert dmap.scale > 0 and len(dmap.base.faces) <= 450
    assert "bake" in json.loads(out.with_suffix(".json").read_text())["stages"]
    scene = Scene((SceneObject.displaced(dmap, appearance=appearance),))
    renderer = FrameRenderer("software-tetra")
    capture = load_capture(capture_dir)
    for i in (0, 17, 31):
        photo = capture.image(i)
        frame = renderer.render(scene, capture.cameras[i])
        mask = photo[..., 3] >= 128
        # measured: IoU 0.97–0.98 and 18.2–19.7 dB, as the 400-face model without it (19.1–19.4 dB)
        assert mask_iou(np.isfinite(frame.depth), mask) > 0.95
        assert psnr(linear_to_srgb8(frame.colour), photo[..., :3], mask) > 17


def test_eval_sizes_take_a_chroma_factor():
    from strata.cli.eval import parse_bases

    assert parse_bases("16,8,8:16,4,4/2") == ((16, 8, 8), (16, 4, 4, 2))
    assert parse_bases("auto:4,2,2") == ("auto", (4, 2, 2))
    for bad in ("16,4,4/3", "16,4/2", "auto/2", "16,4,4/"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_bases(bad)
