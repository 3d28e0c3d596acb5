"""`strata render` on a model and on a scene mixing dynamic-textured and ordinary objects, and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from PIL import Image

from strata.cli import main
from strata.core.camera import intrinsics, look_at
from strata.exchange.glb import write_model_glb
from strata.synthetic.glossy import GlossyModel


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("render")
    write_model_glb(d / "sphere.glb", GlossyModel(size=(16, 32), views=32, basis=(4, 1, 1), rings=8,
                                                  segments=16).build().stored())
    box = trimesh.creation.box(extents=(4.0, 0.2, 4.0))
    box.export(d / "floor.ply")
    Image.fromarray(np.tile(np.uint8([[40], [220]]), (4, 8)).astype(np.uint8)).save(d / "stripes.png")
    scene = {"objects": [{"model": "sphere.glb", "rotate": [-90, 0, 0]},
                         {"mesh": "floor.ply", "translate": [0, -1.2, 0],
                          "material": {"colour": [0.2, 0.6, 0.3], "specular": 0.4}}],
             "lights": [{"direction": [0.2, 1.0, 0.4]}], "background": [0.1, 0.1, 0.1]}
    (d / "scene.json").write_text(json.dumps(scene))
    cams = [look_at([0, 0.5, 4], [0, 0, 0], [0, 1, 0], intrinsics(60, 80, 60), 80, 60, "front.png"),
            look_at([3, 1.0, 2], [0, 0, 0], [0, 1, 0], intrinsics(60, 80, 60), 80, 60, "side.png")]
    (d / "cameras.json").write_text(json.dumps([c.to_dict() for c in cams]))
    return d


def test_one_png_per_camera_with_depth_and_mask(files, tmp_path):
    out = tmp_path / "frames"
    assert main(["render", str(files / "scene.json"), "--cameras", str(files / "cameras.json"), "-o", str(out),
                 "--technique", "software", "--aov", "depth,mask"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["front.depth.npy", "front.mask.png", "front.png",
                                                     "side.depth.npy", "side.mask.png", "side.png"]
    depth = np.load(out / "front.depth.npy")
    mask = np.asarray(Image.open(out / "front.mask.png")) > 0
    assert (np.isfinite(depth) == mask).all() and 0.2 < mask.mean() < 1.0
    assert np.asarray(Image.open(out / "front.png")).shape == (60, 80, 3)


def test_the_scene_mixes_the_dynamic_sphere_and_the_lit_floor(files, tmp_path):
    out = tmp_path / "frames"
    assert main(["render", str(files / "scene.json"), "--cameras", str(files / "cameras.json"), "--index", "0",
                 "-o", str(out), "--technique", "software", "--size", "160x120"]) == 0
    image = np.asarray(Image.open(out / "front.png")).astype(int)
    assert image.shape == (120, 160, 3)
    floor, sphere, background = image[110, 80], image[45:75, 65:95], image[2, 2]
    assert floor[1] > floor[0] + 40  # green Phong floor in front, below the sphere
    assert abs(background - 89).max() <= 1  # linear 0.1 is sRGB 89
    assert sphere.std() > 10 and abs(sphere - background).max(axis=2).mean() > 20  # the painted glossy sphere


def test_without_cameras_one_framing_view(files, tmp_path):
    out = tmp_path / "frames"
    assert main(["render", str(files / "sphere.glb"), "-o", str(out), "--technique", "software", "--size",
                 "64x48"]) == 0
    image = np.asarray(Image.open(out / "view.png"))
    assert image.shape == (48, 64, 3) and image[24, 32].max() > 30 and image[0, 0].max() == 0


def test_missing_model_file(files, tmp_path, run_bad):
    out = tmp_path / "frames"
    assert "nothing.glb: file: not found" in run_bad(["render", str(files / "nothing.glb"), "-o", str(out),
                                                             "--technique", "software"], out)


def test_cameras_file_with_the_wrong_schema(files, tmp_path, run_bad):
    out = tmp_path / "frames"
    bad = tmp_path / "cameras.json"
    bad.write_text(json.dumps([{"file": "a.png", "K": [[1, 0], [0, 1]], "R": np.eye(3).tolist(), "t": [0, 0, 0],
                                "width": 8, "height": 8}]))
    assert "a.png.K: expected shape (3, 3)" in run_bad(["render", str(files / "sphere.glb"), "--cameras",
                                                              str(bad), "-o", str(out), "--technique", "software"], out)
    bad.write_text(json.dumps({"cameras": []}))
    assert "expected a non-empty JSON list" in run_bad(["render", str(files / "sphere.glb"), "--cameras",
                                                              str(bad), "-o", str(out), "--technique", "software"], out)


def test_scene_that_references_a_missing_file(files, tmp_path, run_bad):
    out = tmp_path / "frames"
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": [{"model": str(files / "sphere.glb")}, {"mesh": "gone.ply"}]}))
    line = run_bad(["render", str(scene), "-o", str(out), "--technique", "software"], out)
    assert "objects[1].mesh" in line and "gone.ply not found" in line
    scene.write_text(json.dumps({"objects": [{"mesh": str(files / "floor.ply"),
                                              "material": {"texture": "none.png"}}]}))
    line = run_bad(["render", str(scene), "-o", str(out), "--technique", "software"], out)
    assert "objects[0].material.texture" in line


def test_bad_scene_fields(files, tmp_path, run_bad):
    out = tmp_path / "frames"
    scene = tmp_path / "scene.json"
    for doc, field in (({"objects": []}, "objects"),
                       ({"objects": [{"model": "sphere.glb", "mesh": "floor.ply"}]}, "objects[0]"),
                       ({"objects": [{"mesh": str(files / "floor.ply"), "scale": -1}]}, "objects[0].scale"),
                       ({"objects": [{"mesh": str(files / "floor.ply")}], "lights": [{"direction": [0, 0, 0]}]},
                        "lights[0].direction"),
                       ({"objects": [{"mesh": str(files / "floor.ply"), "translate": [0, "x", 0]}]},
                        "objects[0].translate")):
        scene.write_text(json.dumps(doc))
        assert f": {field}" in run_bad(["render", str(scene), "-o", str(out), "--technique", "software"], out)


def test_a_technique_the_context_cannot_run_names_the_gl_limit(tmp_path, run_bad):
    from strata.synthetic.glossy import random_dynamic_model

    model = tmp_path / "wide.glb"
    write_model_glb(model, random_dynamic_model((100, 20, 20), size=(16, 16)).stored())  # 140 coefficients
    out = tmp_path / "frames"
    line = run_bad(["render", str(model), "-o", str(out), "--technique", "single", "--granularity", "vertex",
                            "--size", "32x24"], out)
    assert "GL_MAX_VERTEX_OUTPUT_COMPONENTS" in line
    line = run_bad(["render", str(model), "-o", str(out), "--technique", "blend", "--granularity", "pixel",
                            "--size", "32x24"], out)
    assert "blend" in line and "pixel" in line


def _relief_model(path):
    """A 2 × 1.5 rectangle with two bumps as a displacement map (``planar`` and ``tetra`` can both draw it)."""
    from strata.core.mesh import quad
    from strata.exchange.glb import write_displaced_glb
    from strata.model.displacement_bake import DisplacementMap

    base = quad(2.0, 1.5)
    v, u = np.mgrid[0:64, 0:64] / 63.0
    height = (0.12 * np.exp(-((u - 0.3) ** 2 + (v - 0.5) ** 2) / 0.01)
              + 0.08 * np.exp(-((u - 0.7) ** 2 + (v - 0.4) ** 2) / 0.02)).astype(np.float32)
    normals = np.zeros((64, 64, 3), np.float32)
    normals[..., 2] = 1
    write_displaced_glb(path, DisplacementMap(base, height, normals, np.float32([[0, 0.12], [0, 0.12]])))


def test_displaced_models_by_tetra_and_planar_agree(tmp_path):
    model = tmp_path / "relief.glb"
    _relief_model(model)
    cams = [look_at([0.3, -3.0, 0.22], [0, 0, 0.04], [0, 0, 1], intrinsics(110, 96, 72), 96, 72, "grazing.png")]
    (tmp_path / "cams.json").write_text(json.dumps([c.to_dict() for c in cams]))
    masks = {}
    for technique in ("tetra", "planar", "software-tetra", "bump"):
        out = tmp_path / technique
        assert main(["render", str(model), "--cameras", str(tmp_path / "cams.json"), "-o", str(out),
                     "--technique", technique, "--aov", "mask"]) == 0
        masks[technique] = np.asarray(Image.open(out / "grazing.mask.png")) > 0
    iou = (masks["tetra"] & masks["planar"]).sum() / (masks["tetra"] | masks["planar"]).sum()
    assert iou > 0.97 and (masks["tetra"] == masks["software-tetra"]).mean() > 0.99
    assert masks["tetra"].sum() > masks["bump"].sum()  # the bumps rise above the base's silhouette


def test_displacement_techniques_refuse_what_they_cannot_draw(files, tmp_path, run_bad):
    out = tmp_path / "frames"
    line = run_bad(["render", str(files / "sphere.glb"), "-o", str(out), "--technique", "tetra"], out)
    assert "STRATA_displacement" in line
    sphere = tmp_path / "sphere_d.glb"
    from strata.core.mesh import uv_sphere
    from strata.exchange.glb import write_displaced_glb
    from strata.model.displacement_bake import DisplacementMap

    base = uv_sphere(1.0, 4, 8)
    write_displaced_glb(sphere, DisplacementMap(base, np.zeros((8, 8), np.float32), np.dstack([np.zeros((8, 8, 2)),
                        np.ones((8, 8, 1))]).astype(np.float32), np.zeros((len(base.faces), 2), np.float32)))
    line = run_bad(["render", str(sphere), "-o", str(out), "--technique", "planar"], out)
    assert "planar" in line and "rectangle" in line
