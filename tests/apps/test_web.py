"""The web viewer (issue 14): `strata web` / `strata serve`, and the page in headless Chromium against the CPU
reference.

The page is served from 127.0.0.1 by a thread (``http.server``, port 0) and driven over the DevTools protocol
(:mod:`strata.apps.web.chromium`): it is loaded with ``?camera=`` and ``?light=``, awaited until its title is
``strata:ready``, and its viewport is captured and compared with ``strata render --technique software`` of the
same camera and light. Chromium's WebGL2 is SwiftShader's, so no GPU is needed. The browser tests skip when
chromium or the pinned three.js (``make web``) is missing.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial.transform import Rotation

from strata.apps.web import copy_gltf_loader, three_folder
from strata.apps.web.chromium import Chromium, find_chromium
from strata.apps.web.server import Served
from strata.cli import main
from strata.core.camera import Camera, intrinsics, look_at
from strata.core.errors import InputError
from strata.eval.relight import psnr
from strata.exchange.model_file import read_model_rotation, write_displaced_glb, write_model_glb
from strata.model.image_plane import image_plane
from strata.model.orientation import capture_orientation
from strata.model.relief import height_field_displacement, projective_displacement
from strata.render.gpu.context import UnsupportedTechnique, create_context
from strata.synthetic.turntable import turntable_cameras
from tests.fixtures.gpu_scenes import view_dependent_model
from tests.fixtures.model_kinds import write_model_kinds

pytestmark = pytest.mark.web

# A capture camera far from the identity: turned, the world origin 2.5 units in front, non-square pixels, skew and
# an off-centre principal point, so every term of the placement and the projection is exercised.
CAPTURE = Camera(np.array([[44.0, 0.4, 19.5], [0.0, 40.0, 13.2], [0.0, 0.0, 1.0]]),
                 Rotation.from_euler("xyz", [20, -35, 75], degrees=True).as_matrix(), np.array([0.2, -0.1, 2.5]),
                 40, 32, "capture.png")
LIGHT_CAMERA = np.array([0.3, -0.35, -0.88]) / np.linalg.norm([0.3, -0.35, -0.88])  # camera frame, toward the light
MIN_PSNR = 32.0


def _three_available() -> bool:
    try:
        three_folder()
    except InputError:
        return False
    return True


needs_browser = pytest.mark.skipif(find_chromium() is None or not _three_available(),
                                   reason="needs chromium (apt-get install chromium) and three.js (make web)")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A view-dependent sphere (with a turntable's +Y-up rotation on its root) and a relightable relief placed in
    CAPTURE's world (the node tree with the capture camera)."""
    d = tmp_path_factory.mktemp("web")
    model, plane = write_model_kinds(d, CAPTURE)
    y, x = np.mgrid[0:32, 0:40] / 40
    # reliefs placed as `strata relief build` places them (on CAPTURE's image plane, with its camera node) but
    # displaced as a plain +z height field over the image's quad (a parallelogram: CAPTURE has skew), the one
    # rectangle the planar caster draws; shaded (no texture) and three-tier; steep enough that the planar caster's
    # 32 fixed samples and the tetrahedral caster's variable rate differ (26–29 dB between them at the grazing view)
    steep = height_field_displacement(plane.quad(), 0.25 * np.sin(30 * x) * np.cos(25 * y))
    placement = capture_orientation([CAPTURE], plane.translation)
    write_displaced_glb(d / "relief.glb", steep, None, placement, plane)
    write_displaced_glb(d / "relief3.glb", steep, replace(model, mesh=plane.quad()), placement, plane)
    # and a relief as `strata relief build` writes it: projective (each texel raised along its pixel's ray) over a
    # grid base whose normals converge on CAPTURE's centre, three-tier, up to 0.2 of the camera's distance
    built = projective_displacement(plane, 0.1 * plane.depth * (1 + np.sin(9 * x) * np.cos(7 * y)))
    write_displaced_glb(d / "built.glb", built, replace(model, mesh=built.base), placement, plane)
    # one cell of it (≤ 20 texels a side): two triangles, but not displaced along one normal
    cell = projective_displacement(plane, np.full((12, 16), 0.05 * plane.depth, np.float32))
    assert len(cell.base.faces) == 2
    write_displaced_glb(d / "cell.glb", cell, None, placement, plane)
    return d


def _reference(d, model, camera: Camera, light: np.ndarray | None, technique: str = "software") -> np.ndarray:
    extra = [f"--light={','.join(f'{v:.17g}' for v in light)}"] if light is not None else []
    # one folder per model, camera, light and technique, rendered once
    key = hashlib.sha1(json.dumps([str(model), camera.to_dict(), extra, technique]).encode()).hexdigest()[:12]
    out = d / f"ref-{model.stem}-{key}"
    if not out.exists():
        (d / "cams.json").write_text(json.dumps([camera.to_dict()]))
        assert main(["render", str(model), "--cameras", str(d / "cams.json"), "--technique", technique, "-o",
                     str(out), *extra]) == 0
    return np.asarray(Image.open(out / camera.name).convert("RGB"))


def page_url(base: str, camera: Camera, light: np.ndarray | None = None, technique: str | None = None) -> str:
    query = {"camera": json.dumps(camera.to_dict())}
    if light is not None:
        query["light"] = ",".join(f"{v:.17g}" for v in light)
    if technique is not None:
        query["technique"] = technique
    return base + "?" + urllib.parse.urlencode(query)


def _screenshot(browser: Chromium, url: str, camera: Camera) -> np.ndarray:
    title = browser.load(url, camera.width + 37, camera.height + 23)  # a larger window: the canvas sits top-left
    assert title == "strata:ready", (title, browser.console[-5:])
    return np.asarray(Image.open(io.BytesIO(browser.screenshot(camera.width + 37, camera.height + 23))).convert("RGB"))


@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None or not _three_available():
        pytest.skip("needs chromium (apt-get install chromium) and three.js (make web)")
    with Chromium(timeout=90) as b:
        yield b


def _compare(d, browser, model, cameras, light, technique="software", page_technique=None):
    """PSNR of the page's picture (``?technique=page_technique``) against ``strata render --technique technique``
    for each camera."""
    site = d / f"site-{model.stem}"
    if not site.exists():
        assert main(["web", str(model), "-o", str(site)]) == 0
    results = []
    with Served(site) as base:
        for camera in cameras:
            shot = _screenshot(browser, page_url(base, camera, light, page_technique), camera)
            ref = _reference(d, model, camera, light, technique)
            inside = shot[:camera.height, :camera.width]
            assert (ref.max(axis=2) > 0).mean() > 0.2  # the model fills a good part of the view
            # nothing outside the canvas: the page's background is black and the canvas is exactly width × height
            outside = shot.copy()
            outside[:camera.height, :camera.width] = 0
            assert outside.max() == 0
            value = psnr(inside, ref, np.ones(ref.shape[:2], bool))
            page = f" ?technique={page_technique}" if page_technique else ""
            print(f"{model.name} {camera.name}{page}: {value:.2f} dB against strata render --technique {technique}")
            results.append(value)
    return results


@needs_browser
def test_a_view_dependent_model_in_the_browser_matches_the_software_renderer(models, browser):
    base = intrinsics(70, 96, 72)
    K = base.copy()
    K[0, 2] += 3.3  # an off-centre principal point
    K[1, 2] -= 2.1
    cameras = [Camera(K, c.R, c.t, 96, 72, c.name) for c in
               (look_at([0.4, 0.8, 3.2], [0, 0, 0], [0, 1, 0], base, 96, 72, "front.png"),
                look_at([-2.5, -1.2, 1.6], [0.1, 0, 0], [0, 0, 1], base, 96, 72, "below.png"))]
    for value in _compare(models, browser, models / "view.glb", cameras, None):
        assert value >= MIN_PSNR  # measured: 34.7 dB; the rest is silhouette pixels on the fill rule's edge


@needs_browser
def test_a_relightable_model_stands_in_its_capture_world_and_matches_the_software_renderer(models, browser):
    light = CAPTURE.R.T @ LIGHT_CAMERA  # world (as strata render --light)
    oblique = look_at(CAPTURE.centre + 0.6 * CAPTURE.R[0] - 0.4 * CAPTURE.R[1], CAPTURE.centre + 2.5 * CAPTURE.R[2],
                      -CAPTURE.R[1], intrinsics(48, 64, 48), 64, 48, "oblique.png")
    for value in _compare(models, browser, models / "relight.glb", [CAPTURE, oblique], light):
        assert value >= MIN_PSNR


@needs_browser
def test_a_displaced_model_in_the_browser_matches_the_tetrahedral_software_caster(models, browser):
    base = intrinsics(80, 96, 72)
    K = base.copy()
    K[0, 2] += 2.7
    cameras = [Camera(K, c.R, c.t, 96, 72, c.name) for c in
               (look_at([0.5, 0.9, 3.4], [0, 0, 0], [0, 1, 0], base, 96, 72, "front.png"),
                look_at([-2.8, -0.6, 1.5], [0, 0.1, 0], [0, 0, 1], base, 96, 72, "side.png"))]
    light = np.array([0.4, 0.7, 0.6]) / np.linalg.norm([0.4, 0.7, 0.6])
    for value in _compare(models, browser, models / "displaced.glb", cameras, light, "software-tetra"):
        assert value >= MIN_PSNR


@needs_browser
def test_a_three_tier_model_in_the_browser_matches_the_tetrahedral_software_caster(models, browser):
    """The relief displaced over the relightable quad (in its surface frame), relit, seen at a grazing angle."""
    K = intrinsics(90, 96, 72)
    cameras = [look_at([0.1, -1.1, 0.8], [0, 0, 0], [0, 0, 1], K, 96, 72, "grazing.png"),
               look_at([0.0, 0.0, 2.0], [0, 0, 0], [0, 1, 0], K, 96, 72, "front.png")]
    light = np.array([-0.4, 0.3, 0.87]) / np.linalg.norm([-0.4, 0.3, 0.87])
    for value in _compare(models, browser, models / "three.glb", cameras, light, "software-tetra"):
        assert value >= MIN_PSNR


def _has_gl() -> bool:
    try:
        create_context().release()
    except UnsupportedTechnique:
        return False
    return True


@needs_browser
@pytest.mark.skipif(not _has_gl(), reason="strata render --technique planar needs an OpenGL 4.3 context")
@pytest.mark.parametrize("name", ["relief.glb", "relief3.glb"])
def test_a_relief_with_technique_planar_matches_the_planar_caster(models, browser, name):
    """?technique=planar draws a one-rectangle base as `strata render --technique planar` does (§5.2.1), through
    the capture camera and at a grazing angle where the tetrahedral caster's picture differs from it."""
    light = CAPTURE.R.T @ LIGHT_CAMERA
    target = CAPTURE.centre + image_plane(CAPTURE).depth * CAPTURE.R[2]
    grazing = look_at(target + 1.1 * CAPTURE.R[1] - 0.5 * CAPTURE.R[2] + 0.2 * CAPTURE.R[0], target, -CAPTURE.R[2],
                      intrinsics(60, 64, 48), 64, 48, "grazing.png")
    for value in _compare(models, browser, models / name, [CAPTURE, grazing], light, "planar", "planar"):
        assert value >= MIN_PSNR  # measured: identical in both views
    # the page's default caster is `strata render`'s default one (tetra) on the same files
    for value in _compare(models, browser, models / name, [CAPTURE, grazing], light, "software-tetra"):
        assert value >= MIN_PSNR  # measured: 79.2 dB and identical through CAPTURE, identical at the grazing view
    # the comparison tells the casters apart: the tetrahedral picture is not the planar one at the grazing view
    tetra, planar = (_reference(models, models / name, grazing, light, t) for t in ("software-tetra", "planar"))
    assert psnr(tetra, planar, np.ones(planar.shape[:2], bool)) < MIN_PSNR  # measured: 26.1 and 29.0 dB


@needs_browser
def test_a_relief_as_strata_relief_build_writes_it_matches_the_tetrahedral_software_caster(models, browser):
    """The projective relief (its grid base's normals converging on the capture's camera) through CAPTURE, where
    each texel is seen at its own pixel, and at a grazing angle."""
    light = CAPTURE.R.T @ LIGHT_CAMERA
    target = CAPTURE.centre + image_plane(CAPTURE).depth * CAPTURE.R[2]
    grazing = look_at(target + 1.1 * CAPTURE.R[1] - 0.5 * CAPTURE.R[2] + 0.2 * CAPTURE.R[0], target, -CAPTURE.R[2],
                      intrinsics(60, 64, 48), 64, 48, "grazing.png")
    for value in _compare(models, browser, models / "built.glb", [CAPTURE, grazing], light, "software-tetra"):
        assert value >= MIN_PSNR


def _drag(browser: Chromium, points: list[tuple[float, float]], modifiers: int) -> None:
    """A left-button drag through ``points`` (CSS pixels), as a user's mouse makes it (DevTools Input domain)."""
    (x, y), rest = points[0], points[1:]
    browser.call("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left", buttons=1, clickCount=1,
                 modifiers=modifiers)
    for x, y in rest:
        browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y, button="left", buttons=1,
                     modifiers=modifiers)
    browser.call("Input.dispatchMouseEvent", type="mouseReleased", x=x, y=y, button="left", buttons=0, clickCount=1,
                 modifiers=modifiers)


def _interactive_frame(browser: Chromium, width: int, height: int) -> tuple[Camera, np.ndarray, np.ndarray]:
    """The interactive page's camera, light and picture once two more frames have been drawn since now."""
    frames = browser.evaluate("strata.frames")
    for _ in range(100):
        if browser.evaluate("strata.frames") >= frames + 2:
            break
        time.sleep(0.05)
    camera = Camera.from_dict({**browser.evaluate("strata.camera"), "file": "drag.png"}, "strata.camera")
    light = np.array(browser.evaluate("strata.light"))
    shot = np.asarray(Image.open(io.BytesIO(browser.screenshot(width, height))).convert("RGB"))
    return camera, light, shot


@needs_browser
def test_shift_drag_moves_the_light_and_the_frame_matches_strata_render_with_that_light(models, browser):
    """Shift-drag in the interactive page: the light goes where the pointer is (a direction on the hemisphere
    toward the viewer, docs/web.md), the orbit stays put, and the frame before and after the drag is `strata render`
    of the camera and light that window.strata reports."""
    site = models / "site-drag"
    assert main(["web", str(models / "relight.glb"), "-o", str(site)]) == 0
    w, h = 96, 72
    with Served(site) as base:
        assert browser.load(base, w, h) == "strata:ready"
        browser.evaluate("document.querySelector('.panel').style.visibility = 'hidden'")  # the picture only
        framed, _, _ = _interactive_frame(browser, w, h)
        # zoom in with the wheel (the default framing fits the whole box, the quad fills 16 % of the view)
        browser.call("Input.dispatchMouseEvent", type="mouseWheel", x=w / 2, y=h / 2, deltaX=0, deltaY=-400)
        camera, before, shot_before = _interactive_frame(browser, w, h)
        assert np.linalg.norm(camera.centre - framed.centre) > 0.1  # the wheel zoomed
        assert (camera.width, camera.height) == (w, h)
        # from the centre to 0.7 of the half-width right and 0.5 of the half-height up, Shift held (modifier 8)
        _drag(browser, [(w / 2 + k * 0.07 * w, h / 2 - k * 0.05 * h) for k in range(6)], modifiers=8)
        moved, after, shot_after = _interactive_frame(browser, w, h)
    assert np.allclose(moved.R, camera.R) and np.allclose(moved.t, camera.t)  # the drag moved the light, not the orbit
    # the pointer at canvas (x, y) = (0.7, −0.5) of the half-extents: toward the light (x, y, −√(1 − x² − y²)) in
    # the camera's frame (OpenCV: y down, z forward), i.e. to the right, up and toward the viewer
    np.testing.assert_allclose(camera.R @ after, [0.7, -0.5, -np.sqrt(1 - 0.49 - 0.25)], atol=1e-9)
    assert np.degrees(np.arccos(np.clip(before @ after, -1, 1))) > 30
    for light, shot in ((before, shot_before), (after, shot_after)):
        ref = _reference(models, models / "relight.glb", camera, light)
        assert (ref.max(axis=2) > 0).mean() > 0.2
        value = psnr(shot, ref, np.ones(ref.shape[:2], bool))
        print(f"relight.glb interactive, light {np.round(light, 3)} ({(ref.max(axis=2) > 0).mean():.0%} covered): "
              f"{value:.2f} dB against strata render")
        assert value >= MIN_PSNR
    change = psnr(shot_before, shot_after, np.ones((h, w), bool))
    print(f"relight.glb interactive: before against after the drag {change:.2f} dB")
    assert change < 25  # and the picture did change


@needs_browser
def test_bad_page_parameters_set_an_error_title(models, browser):
    site = models / "site-bad"
    assert main(["web", str(models / "view.glb"), "-o", str(site)]) == 0
    with Served(site) as base:
        title = browser.load(base + "?camera=" + urllib.parse.quote('{"K": 3}'), 64, 48)
        assert title.startswith("strata:error: camera.K")
        query = urllib.parse.urlencode({"camera": json.dumps(CAPTURE.to_dict()), "light": "0,0"})
        title = browser.load(base + "?" + query, 64, 48)
        assert title.startswith("strata:error: light")
        assert browser.load(page_url(base, CAPTURE, technique="pom"), 64, 48).startswith("strata:error: technique")
        title = browser.load(page_url(base, CAPTURE, technique="planar"), 64, 48)
        assert title == "strata:error: technique=planar: the model has no displacement"
    site = models / "site-bad-planar"
    assert main(["web", str(models / "displaced.glb"), "-o", str(site)]) == 0
    with Served(site) as base:
        title = browser.load(page_url(base, CAPTURE, technique="planar"), 64, 48)
        assert title.startswith("strata:error: technique=planar: needs a model whose base is one rectangle"), title
    for name, expect in (("built.glb", "needs a model whose base is one rectangle"),  # a grid, as relief build's
                         ("cell.glb", "needs a base displaced along one normal")):  # one cell of one
        site = models / f"site-bad-planar-{Path(name).stem}"
        assert main(["web", str(models / name), "-o", str(site)]) == 0
        with Served(site) as base:
            title = browser.load(page_url(base, CAPTURE, technique="planar"), 64, 48)
            assert title.startswith(f"strata:error: technique=planar: {expect}"), title


@needs_browser
def test_the_interactive_page_orbits_with_its_controls_and_counts_frames(models, browser):
    site = models / "site-interactive"
    assert main(["web", str(models / "relight.glb"), "-o", str(site)]) == 0
    with Served(site) as base:
        assert browser.load(base, 200, 150) == "strata:ready"
        assert browser.evaluate("document.querySelector('canvas').clientWidth") == 200
        assert browser.evaluate("document.querySelector('input[type=range]').max") == "5"  # the Y basis count
        for _ in range(50):
            if "fps" in (browser.evaluate("document.querySelector('.panel').textContent") or ""):
                break
            time.sleep(0.1)
        assert "fps" in browser.evaluate("document.querySelector('.panel').textContent")
        assert "Shift-drag" in browser.evaluate("document.querySelector('.panel').textContent")
        assert browser.evaluate("strataBench(2)") > 0


@needs_browser
def test_without_webgl2_the_page_shows_the_mean_texture(models):
    site = models / "site-nowebgl"
    assert main(["web", str(models / "view.glb"), "-o", str(site)]) == 0
    with Served(site) as base, Chromium(extra_flags=("--disable-webgl2", "--disable-webgl")) as plain:
        title = plain.load(base, 200, 150)
        assert title.startswith("strata:error: WebGL2 is not available"), title
        for _ in range(50):
            if plain.evaluate("document.querySelector('img.mean') && document.querySelector('img.mean').complete"):
                break
            time.sleep(0.1)
        assert plain.evaluate("document.querySelector('img.mean').naturalWidth") == 64  # the mean texture's width


STOCK_PAGE = """<!doctype html><meta charset="utf-8">
<script type="importmap">{"imports": {"three": "./three.module.js"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "./jsm/loaders/GLTFLoader.js";
new GLTFLoader().load("model.glb", (gltf) => {
  const materials = [];
  gltf.scene.traverse((o) => { if (o.isMesh) materials.push(o.material.type); });
  const size = new THREE.Box3().setFromObject(gltf.scene).getSize(new THREE.Vector3());
  document.title = "strata:" + JSON.stringify({ materials, size: size.toArray() });
}, undefined, (e) => { document.title = "strata:error " + e; });
</script>"""


@needs_browser
@pytest.mark.parametrize("unlit", [False, True])
def test_three_js_own_gltf_loader_shows_a_capture_standing_and_unlit_when_asked(models, browser, tmp_path, unlit):
    """The file as any three.js app opens it (the stock GLTFLoader, not Strata's viewer): a model tall along the
    capture's up (+z) stands along three.js's +Y, and ``unlit`` gives the unshaded MeshBasicMaterial."""
    model = view_dependent_model()
    tall = replace(model, mesh=replace(model.mesh, positions=model.mesh.positions * np.array([0.3, 0.5, 1.0])))
    site = tmp_path / "stock"
    site.mkdir()
    write_model_glb(site / "model.glb", tall, capture_orientation(turntable_cameras(12), np.zeros(3)), unlit=unlit)
    copy_gltf_loader(three_folder(), site)
    (site / "index.html").write_text(STOCK_PAGE)
    with Served(site) as base:
        title = browser.load(base, 64, 64)
    assert not title.startswith("strata:error"), title
    seen = json.loads(title.removeprefix("strata:"))
    assert seen["materials"] == ["MeshBasicMaterial" if unlit else "MeshStandardMaterial"]
    turned = tall.mesh.positions @ read_model_rotation(site / "model.glb").T  # the root node's rotation, as written
    np.testing.assert_allclose(seen["size"], np.ptp(turned, axis=0), rtol=1e-4)
    assert abs(seen["size"][1] - np.ptp(tall.mesh.positions[:, 2])) < 1e-4  # the capture's up (+z) is three's +Y


def test_web_writes_a_self_contained_site(models, tmp_path):
    if not _three_available():
        pytest.skip("three.js is not installed (make web)")
    site = tmp_path / "site"
    assert main(["web", str(models / "view.glb"), "-o", str(site)]) == 0
    names = {str(p.relative_to(site)) for p in site.rglob("*") if p.is_file()}
    assert {"index.html", "model.glb", "viewer.js", "glb.js", "dynamic.frag", "vendor/three/three.module.js",
            "vendor/three/three.core.js", "vendor/three/LICENSE", "vendor/three/OrbitControls.js"} <= names
    assert (site / "model.glb").read_bytes() == (models / "view.glb").read_bytes()
    for name in names:  # nothing fetched from another origin
        if name.endswith((".html", ".js")) and not name.startswith("vendor/"):
            text = (site / name).read_text()
            assert "http://" not in text and "https://" not in text, name


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_web_refuses_bad_input_with_one_line_and_writes_nothing(models, tmp_path, capsys):
    site = tmp_path / "site"
    assert main(["web", str(tmp_path / "missing.glb"), "-o", str(site)]) == 2
    assert "missing.glb" in _one_error_line(capsys) and not site.exists()
    plain = tmp_path / "plain.glb"
    trimesh.creation.box().export(plain)
    assert main(["web", str(plain), "-o", str(site)]) == 2
    assert "plain.glb" in _one_error_line(capsys) and not site.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for extra in ([], ["--overwrite"]):
        assert main(["web", str(models / "view.glb"), "-o", str(mine), *extra]) == 2
        assert "mine" in _one_error_line(capsys)
        assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "plain.glb"]


def test_web_says_in_one_line_when_three_is_missing(models, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("STRATA_THREE", str(tmp_path / "nothing"))
    assert main(["web", str(models / "view.glb"), "-o", str(tmp_path / "site")]) == 2
    line = _one_error_line(capsys)
    assert "three" in line and "make web" in line and not (tmp_path / "site").exists()


def test_serve_prints_the_url_serves_the_site_and_stops_on_ctrl_c(models):
    if not _three_available():
        pytest.skip("three.js is not installed (make web)")
    # SIGINT at its default in the child, as an interactive shell gives it: a suite started as a background job of
    # a non-interactive shell (`make test &` in a script) has SIGINT ignored, that is inherited through exec, and
    # Python then installs no KeyboardInterrupt handler, so the server would never stop
    proc = subprocess.Popen([sys.executable, "-m", "strata", "serve", str(models / "view.glb"), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stdout.readline()
        assert line.startswith("serving ") and "http://127.0.0.1:" in line, line
        url = line.split(" at ")[1].split()[0]
        assert b"viewer.js" in urllib.request.urlopen(url, timeout=10).read()
        glb = urllib.request.urlopen(url + "model.glb", timeout=10).read()
        assert glb == (models / "view.glb").read_bytes()
        proc.send_signal(signal.SIGINT)
        # communicate, not wait: it drains the pipes, so the server can never block on a full stderr while it stops
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
