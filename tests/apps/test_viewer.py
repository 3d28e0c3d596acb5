"""`strata view`: the orbit and light controls, and a real window under Xvfb showing what the renderer draws."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest
from fixtures.displacement_maps import sphere_map
from PIL import Image

from strata.apps.viewer import Orbit, trackball_light
from strata.core.colour import linear_to_srgb8
from strata.eval.relight import psnr
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.exchange.scene_file import load_scene
from strata.render.frame_renderer import FrameRenderer
from strata.synthetic.glossy import GlossyModel


def test_orbit_looks_at_its_target_from_its_distance():
    orbit = Orbit(np.array([1.0, 2.0, 3.0]), 5.0)
    for dx, dy in ((0, 0), (80, -30), (-200, 400)):
        orbit.drag(dx, dy)
        cam = orbit.camera(64, 48)
        assert np.linalg.norm(cam.centre - orbit.target) == pytest.approx(5.0)
        u, v = cam.project(orbit.target[None])[0][0]
        assert (u, v) == pytest.approx((31.5, 23.5))
    assert -1.5 <= orbit.elevation <= 1.5
    orbit.zoom(2)
    assert orbit.distance == pytest.approx(5.0 * 0.81)


def test_dragging_the_light_right_turns_it_toward_the_camera_right():
    orbit = Orbit(np.zeros(3), 4.0, azimuth=0.3)
    cam = orbit.camera(64, 48)
    light = -cam.R[2]  # toward the camera
    turned = trackball_light(light, cam, 50, 0)
    assert np.linalg.norm(turned) == pytest.approx(1.0)
    assert turned @ cam.R[0] > 0.3  # moved toward image right
    assert trackball_light(light, cam, 0, 0) is light


def needs_xvfb(test):
    """A window test: it needs the GL (marked gpu) and Xvfb (skipped without it)."""
    reason = "needs Xvfb (apt-get install xvfb; .ci/run installs it)"
    return pytest.mark.gpu(pytest.mark.skipif(shutil.which("xvfb-run") is None, reason=reason)(test))


def _window_against_offscreen(tmp_path, model, technique: str) -> float:
    """PSNR of `strata view MODEL --technique T` (a real window under Xvfb) against FrameRenderer offscreen."""
    shot = tmp_path / "shot.png"
    result = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "strata", "view",
                             str(model), "--technique", technique, "--size", "160x120", "--frames", "3",
                             "--screenshot", str(shot)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    window = np.asarray(Image.open(shot))
    scene = load_scene(model)
    renderer = FrameRenderer(technique, "pixel")
    frame = renderer.render(scene, Orbit.framing(scene).camera(160, 120))
    renderer.release()
    assert window.shape == (120, 160, 3)
    return psnr(window, linear_to_srgb8(frame.colour), np.ones((120, 160), bool))


@needs_xvfb
def test_the_window_shows_what_the_renderer_draws(tmp_path):
    model = tmp_path / "sphere.glb"
    write_model_glb(model, GlossyModel(size=(32, 64), views=48, basis=(6, 2, 2)).build().stored())
    assert _window_against_offscreen(tmp_path, model, "single") > 40


@needs_xvfb
def test_a_displaced_model_opens_in_the_window(tmp_path):
    model = tmp_path / "displaced.glb"
    write_displaced_glb(model, sphere_map(1, 64))
    assert _window_against_offscreen(tmp_path, model, "tetra") > 40


@needs_xvfb
def test_the_live_hull_window_shows_the_gpu_hull_of_the_masks(tmp_path):
    """`strata view CAPTURE --hull` (issue 16): a real window under Xvfb against the offscreen GPU hull."""
    import math

    from strata.capture.bbox import silhouette_bbox
    from strata.capture.formats import load_capture
    from strata.model.orientation import capture_up
    from strata.render.gpu.visual_hull import GpuVisualHull
    from strata.synthetic.turntable import write_synthetic_capture

    capture_dir = write_synthetic_capture(tmp_path / "capture", views=12, size=(120, 90))
    shot = tmp_path / "hull.png"
    result = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "strata", "view",
                             str(capture_dir), "--hull", "--size", "160x120", "--frames", "3", "--screenshot",
                             str(shot)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    capture = load_capture(capture_dir)
    masks = capture.all_masks()
    lo, hi = silhouette_bbox(capture.cameras, masks)
    up, _, _ = capture_up(capture.cameras, (lo + hi) / 2)
    orbit = Orbit((lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2 / math.sin(math.radians(20.0)), tuple(up))
    hull = GpuVisualHull(capture.cameras, masks, (lo, hi))
    frame = hull.render(orbit.camera(160, 120))
    hull.release()
    window = np.asarray(Image.open(shot))
    assert np.isfinite(frame.depth).mean() > 0.05
    assert psnr(window, linear_to_srgb8(frame.colour), np.ones((120, 160), bool)) > 40
