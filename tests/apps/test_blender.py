"""The Blender add-on (issue 16): `strata blender render` through PyPI's bpy against the CPU reference, the add-on
zip installed into Blender, and the CLI's refusals.

Blender runs from ``.venv-blender`` (``make blender``); the tests that need it skip, saying so, when it is missing.
Each render is compared with ``strata render --technique software`` of the same camera and light over the
object's pixels (non-black in either picture). Renders are small (64×48 … 96×72) with one sample per pixel.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import zipfile

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial.transform import Rotation

from strata.apps.blender import ADDON_NAME, blender_python
from strata.apps.blender.strata_blender.cameras import blender_camera, projection
from strata.apps.blender.strata_blender.glb import padded_sphere_table
from strata.cli import main
from strata.core.camera import Camera, intrinsics, look_at
from strata.core.errors import InputError
from strata.eval.relight import psnr
from strata.model import direction_lut
from tests.fixtures.model_kinds import write_model_kinds

pytestmark = pytest.mark.slow
MIN_PSNR = 30.0


def _has_blender() -> bool:
    try:
        blender_python()
    except InputError:
        return False
    return True


needs_blender = pytest.mark.skipif(not _has_blender(), reason="needs .venv-blender with bpy (run `make blender`)")

# A turned capture camera with non-square pixels and an off-centre principal point (no skew: Blender has none).
CAPTURE = Camera(np.array([[44.0, 0.0, 19.5], [0.0, 40.0, 13.2], [0.0, 0.0, 1.0]]),
                 Rotation.from_euler("xyz", [20, -35, 75], degrees=True).as_matrix(), np.array([0.2, -0.1, 2.5]),
                 40, 32, "capture.png")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A view-dependent sphere under a turntable's +Y-up root rotation, a relightable relief on CAPTURE's image
    plane, a displacement map without a dynamic texture and one with (three tiers)."""
    d = tmp_path_factory.mktemp("blender")
    write_model_kinds(d, CAPTURE)
    return d


def _vector(v) -> str:
    return ",".join(f"{x:.17g}" for x in v)


def _pictures(d, command: str, model, cameras, light, extra=()) -> dict:
    """``command``: "blender", or the technique of ``strata render`` ("software", "software-tetra")."""
    tag = f"{command}-{model.stem}-{'-'.join(extra) or 'default'}-{'lit' if light is not None else 'unlit'}-" + \
        "-".join(c.name for c in cameras)
    (d / f"{tag}.json").write_text(json.dumps([c.to_dict() for c in cameras]))
    out = d / tag
    args = ["blender", "render"] if command == "blender" else ["render", "--technique", command]
    light_args = [f"--light={_vector(light)}"] if light is not None else []
    if not out.exists():  # each reference once (every engine is compared with it)
        assert main([*args, str(model), "--cameras", str(d / f"{tag}.json"), "-o", str(out), *light_args,
                     *extra]) == 0
    return {c.name: np.asarray(Image.open(out / c.name).convert("RGB")) for c in cameras}


def _compare(d, model, cameras, light, engine, reference="software") -> list[float]:
    """PSNR over the object's pixels (non-black in either picture) against ``strata render --technique
    reference``, per camera."""
    return [value for value, _, _ in _coverage_compare(d, model, cameras, light, engine, reference)]


def _coverage_compare(d, model, cameras, light, engine, reference) -> list[tuple[float, float, float]]:
    """Per camera: PSNR over the object's pixels, PSNR over the pixels both pictures cover, and the fraction of
    the object's pixels that only one picture covers (silhouettes, and pinholes of a ray caster)."""
    ours = _pictures(d, "blender", model, cameras, light, ("--engine", engine))
    theirs = _pictures(d, reference, model, cameras, light)
    values = []
    for camera in cameras:
        a, b = ours[camera.name], theirs[camera.name]
        mask = (a.max(axis=2) > 0) | (b.max(axis=2) > 0)
        both = (a.max(axis=2) > 0) & (b.max(axis=2) > 0)
        assert mask.mean() > 0.2  # the model fills a good part of the view
        values.append((psnr(a, b, mask), psnr(a, b, both), float((mask & ~both).sum() / mask.sum())))
        print(f"{model.name} {camera.name} blender {engine}: {values[-1][0]:.2f} dB against strata render {reference}"
              f" ({values[-1][1]:.2f} dB where both cover; {100 * values[-1][2]:.2f} % covered by one)")
    return values


def _view_cameras() -> list[Camera]:
    base = intrinsics(70, 96, 72)
    K = base.copy()
    K[0, 2] += 3.3  # an off-centre principal point
    K[1, 2] -= 2.1
    K[1, 1] *= 1.1  # non-square pixels
    return [Camera(K, c.R, c.t, 96, 72, c.name) for c in
            (look_at([0.4, 0.8, 3.2], [0, 0, 0], [0, 1, 0], base, 96, 72, "front.png"),
             look_at([-2.5, -1.2, 1.6], [0.1, 0, 0], [0, 0, 1], base, 96, 72, "below.png"))]


@needs_blender
@pytest.mark.parametrize("engine", ["eevee", "cycles"])
def test_a_view_dependent_model_in_blender_matches_the_software_renderer(models, engine):
    for value in _compare(models, models / "view.glb", _view_cameras(), None, engine):
        assert value >= MIN_PSNR  # measured: 63–64 dB (EEVEE), 80 dB and identical (Cycles)


@needs_blender
@pytest.mark.parametrize("engine", ["eevee", "cycles"])
def test_a_relightable_model_in_blender_follows_its_light_and_matches_the_software_renderer(models, engine):
    light = CAPTURE.R.T @ (np.array([0.3, -0.35, -0.88]) / np.linalg.norm([0.3, -0.35, -0.88]))  # world
    oblique = look_at(CAPTURE.centre + 0.6 * CAPTURE.R[0] - 0.4 * CAPTURE.R[1], CAPTURE.centre + 2.5 * CAPTURE.R[2],
                      -CAPTURE.R[1], intrinsics(48, 64, 48), 64, 48, "oblique.png")
    for value in _compare(models, models / "relight.glb", [CAPTURE, oblique], light, engine):
        assert value >= MIN_PSNR  # measured: 64 dB (EEVEE), 78 dB (Cycles)
    # without --light both light it from the capture camera, as strata render does; the pictures differ
    default = _compare(models, models / "relight.glb", [CAPTURE], None, engine)
    assert default[0] >= MIN_PSNR
    lit = _pictures(models, "blender", models / "relight.glb", [CAPTURE], light, ("--engine", engine))
    unlit = _pictures(models, "blender", models / "relight.glb", [CAPTURE], None, ("--engine", engine))
    assert np.abs(lit[CAPTURE.name].astype(int) - unlit[CAPTURE.name]).mean() > 2.0


@needs_blender
@pytest.mark.parametrize("engine", ["eevee", "cycles"])
def test_a_displaced_model_in_blender_matches_the_tetra_caster(models, engine):
    """True displacement S = P + d N (Cycles: adaptive subdivision; EEVEE: 4 uniform steps) shaded by the normal
    map as strata render shades a displacement map alone. Silhouettes differ by a few pixels: the two surfaces
    are approximated differently (micropolygons, tetrahedra), and the caster leaves pinholes at chart seams
    that Cycles' watertight dicing fills."""
    for whole, inside, alone in _coverage_compare(models, models / "displaced.glb", _view_cameras(), None, engine,
                                                  "software-tetra"):
        assert inside >= 35.0  # measured: 40–55 dB (both engines; a seam pixel or two reads another texel)
        assert alone <= 0.015  # measured: 0.1–1.1 %: 3–23 of about 2000 pixels
        assert whole >= 24.0  # measured: 30 dB (EEVEE), 26–27 dB (Cycles)


@needs_blender
@pytest.mark.parametrize("engine", ["eevee", "cycles"])
def test_a_three_tier_model_in_blender_draws_its_dynamic_texture_on_the_displaced_surface(models, engine):
    """The relief (a quad at z = 0, d = 0.08 sin 9x cos 7y) with its relightable texture looked up at the
    displaced point, seen from the front and at a slant where the relief hides parts of itself."""
    light = np.array([0.3, -0.35, 0.88]) / np.linalg.norm([0.3, -0.35, 0.88])
    cameras = [look_at([0.1, -0.15, 1.5], [0, 0, 0], [0, 1, 0], intrinsics(60, 64, 48), 64, 48, "front.png"),
               look_at([0.9, -0.6, 0.7], [0, 0, 0.02], [0, 0, 1], intrinsics(60, 64, 48), 64, 48, "slant.png")]
    for whole, inside, alone in _coverage_compare(models, models / "three.glb", cameras, light, engine,
                                                  "software-tetra"):
        assert inside >= MIN_PSNR and alone <= 0.03 and whole >= 20.0


def test_the_addon_camera_and_table_conventions_match_strata():
    """Outside Blender: the camera conversion inverts back to K (sensor fit, shift, pixel aspect), and the padded
    sphere table equals strata's own."""
    K = np.array([[80.0, 0.0, 41.3], [0.0, 72.5, 27.9], [0.0, 0.0, 1.0]])
    camera = blender_camera(K, np.eye(3), np.zeros(3), 96, 64, np.eye(4))
    assert np.allclose(projection(camera), K) and min(camera.pixel_aspect_x, camera.pixel_aspect_y) == 1.0
    assert np.allclose(camera.matrix_world[:3, :3], np.diag([1.0, -1.0, -1.0]))  # looks down −z with +y up
    table = np.random.default_rng(0).normal(size=(5, 5, 3))
    assert np.array_equal(padded_sphere_table(table), direction_lut.padded_sphere_table(table))


def test_blender_addon_writes_a_zip_of_the_addon_and_never_overwrites_unasked(tmp_path, capsys):
    dest = tmp_path / "strata_blender.zip"
    assert main(["blender", "addon", "-o", str(dest)]) == 0
    with zipfile.ZipFile(dest) as archive:
        names = set(archive.namelist())
        assert {f"{ADDON_NAME}/__init__.py", f"{ADDON_NAME}/nodes.py", f"{ADDON_NAME}/blender_manifest.toml"} <= names
        assert "bl_info" in archive.read(f"{ADDON_NAME}/__init__.py").decode()
        assert not any("__pycache__" in n for n in names)
        for name in names:  # the add-on runs inside Blender, where strata is not installed
            assert not re.search(r"^\s*(from|import) strata[\s.]", archive.read(name).decode(), re.M), name
    assert main(["blender", "addon", "-o", str(dest)]) == 2
    assert "--overwrite" in _one_error_line(capsys)
    assert main(["blender", "addon", "-o", str(dest), "--overwrite"]) == 0
    assert main(["blender", "addon", "-o", str(tmp_path / "addon.txt")]) == 2
    assert "zip" in _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["strata_blender.zip"]


@needs_blender
def test_the_addon_zip_installs_into_blender_and_imports_a_model(models, tmp_path):
    dest = tmp_path / "addon.zip"
    assert main(["blender", "addon", "-o", str(dest)]) == 0
    script = tmp_path / "install.py"
    script.write_text(f"""
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.preferences.addon_install(filepath={str(dest)!r})
bpy.ops.preferences.addon_enable(module={ADDON_NAME!r})
assert bpy.ops.import_scene.strata(filepath={str(models / 'view.glb')!r}) == {{"FINISHED"}}
material = next(m for m in bpy.data.materials if m.get("strata_extension"))
kinds = {{n.type for n in material.node_tree.nodes}}
assert {{"EMISSION", "TEX_IMAGE", "VECT_TRANSFORM", "NEW_GEOMETRY"}} <= kinds, kinds
print("strata-addon-ok", len(material.node_tree.nodes))
""")
    env = {**os.environ, "BLENDER_USER_SCRIPTS": str(tmp_path / "scripts"),
           "BLENDER_USER_CONFIG": str(tmp_path / "config")}  # never the user's own Blender set-up
    run = subprocess.run([str(blender_python()), str(script)], capture_output=True, text=True, env=env, timeout=300)
    assert "strata-addon-ok" in run.stdout, run.stdout[-2000:] + run.stderr[-2000:]
    assert (tmp_path / "scripts" / "addons" / ADDON_NAME / "nodes.py").is_file()


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_blender_render_refuses_bad_input_with_one_line_and_writes_nothing(models, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    cameras = tmp_path / "cameras.json"
    cameras.write_text(json.dumps([CAPTURE.to_dict()]))
    plain = tmp_path / "plain.glb"
    trimesh.creation.box().export(plain)
    corrupt = tmp_path / "corrupt.glb"
    corrupt.write_bytes((models / "view.glb").read_bytes()[:300])
    cases = [(tmp_path / "missing.glb", cameras, "missing.glb: file"),
             (plain, cameras, "plain.glb: "),
             (corrupt, cameras, "corrupt.glb: ")]
    bad_cameras = {"not-a-list.json": "{}", "no-k.json": json.dumps([{"R": np.eye(3).tolist(), "t": [0, 0, 0],
                                                                      "width": 4, "height": 4, "file": "a.png"}])}
    for name, text in bad_cameras.items():
        (tmp_path / name).write_text(text)
        cases.append((models / "view.glb", tmp_path / name, name))
    for model, cams, expected in cases:
        assert main(["blender", "render", str(model), "--cameras", str(cams), "-o", str(out)]) == 2
        line = _one_error_line(capsys)
        assert expected in line, line
        assert not out.exists()
    monkeypatch.setenv("STRATA_BLENDER_PYTHON", str(tmp_path / "no-python"))
    assert main(["blender", "render", str(models / "view.glb"), "--cameras", str(cameras), "-o", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "make blender" in line and "STRATA_BLENDER_PYTHON" in line and not out.exists()
