"""`strata render` on a model and on a scene mixing dynamic-textured and ordinary objects, and its bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from PIL import Image

from strata.cli import main
from strata.core.camera import intrinsics, look_at
from strata.exchange.model_file import write_model_glb
from strata.synthetic.glossy import GlossyModel

pytestmark = pytest.mark.gpu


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
    assert sorted(p.name for p in out.iterdir()) == [".strata-output.json", "front.depth.npy", "front.mask.png",
                                                     "front.png", "side.depth.npy", "side.mask.png", "side.png"]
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
    assert "a.png.K: expected a list of 3 × 3 numbers" in run_bad(["render", str(files / "sphere.glb"), "--cameras",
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


@pytest.mark.parametrize(("change", "expect"), [
    ({"scale": True}, "objects[0].scale: expected a number, got true"),
    ({"translate": ["1", "0", "0"]}, "objects[0].translate: expected a list of 3 numbers, got '1' at [0]"),
    ({"rotate": [0, float("nan"), 0]}, "objects[0].rotate: contains a non-finite number (NaN at [1])"),
    ({"transform": [[float("inf")] * 4] * 4},
     "objects[0].transform: contains a non-finite number (Infinity at [0][0])"),
    ({"transform": "identity"}, "objects[0].transform: expected a list of 4 × 4 numbers, got 'identity'"),
    ({"mesh": 5}, "objects[0].mesh: expected a non-empty string, got 5"),
    ({"material": {"shininess": "32"}}, "objects[0].material.shininess: expected a number, got '32'"),
    ({"material": {"specular": -1}}, "objects[0].material.specular: must be ≥ 0, got -1"),
])
def test_untyped_scene_fields(files, tmp_path, run_bad, change, expect):
    out, scene = tmp_path / "frames", tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": [{"mesh": str(files / "floor.ply")} | change]}))
    assert run_bad(["render", str(scene), "-o", str(out), "--technique", "software"], out).endswith(expect)


@pytest.mark.parametrize(("doc", "expect"), [
    ({"lights": 5}, "lights: expected a list, got 5"),
    ({"lights": [[0, 1, 0]]}, "lights[0]: expected an object, got [0, 1, 0]"),
    ({"ambient": [1, 1, True]}, "ambient: expected a list of 3 numbers, got true at [2]"),
    ({"up": [0, 0, 0]}, "up: must not be zero"),
])
def test_untyped_scene_lights_and_colours(files, tmp_path, run_bad, doc, expect):
    out, scene = tmp_path / "frames", tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": [{"mesh": str(files / "floor.ply")}]} | doc))
    assert run_bad(["render", str(scene), "-o", str(out), "--technique", "software"], out).endswith(expect)


@pytest.mark.parametrize(("index", "face"), [(9, 1), (-1, 1)])
def test_a_mesh_face_index_out_of_range_is_one_line(tmp_path, run_bad, index, face):
    ply = tmp_path / "bad.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                   "element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                   f"3 0 1 2\n3 0 2 {index}\n")
    out = tmp_path / "frames"
    line = run_bad(["render", str(ply), "-o", str(out), "--technique", "software", "--size", "32x24"], out)
    assert line.endswith(f"bad.ply: faces[{face}]: vertex index {index} is outside 0..3")


def test_a_frame_memory_cannot_hold_is_refused_before_allocating(files, tmp_path):
    """--size 100000x100000 would need terabytes: refused with the bytes, and the process never grows.

    The child's peak is the kernel's VmHWM: Linux carries ru_maxrss over fork and exec, so getrusage in a child
    of this (large) test process reports the parent's size; getrusage is the fallback elsewhere."""
    out = tmp_path / "frames"
    code = (
        "import resource\n"
        "from strata.cli import main\n"
        f"rc = main(['render', {str(files / 'scene.json')!r}, '-o', {str(out)!r}, '--technique', 'software', "
        "'--size', '100000x100000'])\n"
        "try:\n"
        "    peak = next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM:'))\n"
        "except (OSError, StopIteration):\n"
        "    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(rc, peak)\n")
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    rc, peak_kib = map(int, child.stdout.split())
    err = child.stderr.strip().splitlines()
    assert rc == 2 and len(err) == 1, child.stderr
    assert "--size: size: a 100000×100000 frame" in err[0] and "TiB of memory, more than the" in err[0]
    assert peak_kib < 200 * 1024, f"peak {peak_kib / 1024:.0f} MB"
    assert not out.exists()


@pytest.mark.parametrize("command", ["render", "view"])
def test_the_frame_size_bound_holds_for_every_command_that_takes_size(files, tmp_path, run_bad, command):
    out = tmp_path / "frames"
    argv = [command, str(files / "scene.json"), "--size", "200000x100000"]
    line = run_bad(argv + (["-o", str(out)] if command == "render" else []), out)
    assert "--size: size: a 200000×100000 frame" in line


def test_every_command_describes_itself_in_a_whole_sentence():
    from strata.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name, sub in commands.items():
        assert sub.description and sub.description.rstrip().endswith("."), (name, sub.description)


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
    from strata.exchange.model_file import write_displaced_glb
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
    sphere = tmp_path / "sphere_d.glb"
    from strata.core.mesh import uv_sphere
    from strata.exchange.model_file import write_displaced_glb
    from strata.model.displacement_bake import DisplacementMap

    base = uv_sphere(1.0, 4, 8)
    write_displaced_glb(sphere, DisplacementMap(base, np.zeros((8, 8), np.float32), np.dstack([np.zeros((8, 8, 2)),
                        np.ones((8, 8, 1))]).astype(np.float32), np.zeros((len(base.faces), 2), np.float32)))
    line = run_bad(["render", str(sphere), "-o", str(out), "--technique", "planar"], out)
    assert "planar" in line and "rectangle" in line
