"""Benchmark: frames per second of the web viewer's shaders in headless Chromium, as a ratio to three.js's own
textured material on the same mesh, measured in the same run (issue 14).

Four models, made in the run: a view-dependent glossy sphere (:class:`strata.synthetic.glossy.GlossyModel`), the
light stage's relief fitted as a relightable dynamic texture over its image plane
(:mod:`strata.synthetic.light_stage`), that relief's height field as a displacement map over the quad (drawn by
tetrahedral ray casting, Lambert-shaded by its normal map), and the three tiers (the relief displaced with the
dynamic texture at the hit). Each is written with ``strata web``, served from 127.0.0.1 and opened in headless
Chromium (SwiftShader's WebGL2: the CPU does the GPU's work here, so the absolute numbers say little; the ratios
say what our shaders cost against the simplest textured draw) with ``?camera=`` a view framing it at ``--frame``.

Per model, ``window.strataBench(n)`` draws n frames, each waited for (a one-pixel ``readPixels``), with our shader
and then with ``?material=mean``'s reference: three.js's ``MeshBasicMaterial`` with the model's mean texture (its
``baseColorTexture``; for the displaced model without appearance, its normal map) on the base mesh. n is chosen
so each timing lasts about ``--seconds``; the two are alternated ``--rounds`` times and the best of each kept.

Needs chromium and the pinned three.js (``make web``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import urllib.parse
from dataclasses import replace
from pathlib import Path

import numpy as np

from strata.apps.web.chromium import Chromium, find_chromium
from strata.apps.web.server import Served
from strata.cli import main as strata
from strata.core.camera import Camera, intrinsics
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.exchange.scene_file import load_scene
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import image_plane
from strata.model.relief import height_field_displacement
from strata.model.relightable import fit_relightable
from strata.render.scene import framing_camera
from strata.synthetic.glossy import GlossyModel
from strata.synthetic.light_stage import light_directions, relief_height, render_light_stage, scene_layout

OUT = Path(__file__).resolve().parent / "out"


def build_models(folder: Path, size: tuple[int, int]) -> dict[str, Path]:
    w, h = size
    models = {"view-dependent": write_model_glb(folder / "view.glb", GlossyModel(
        size=(128, 256), rings=24, segments=48, views=64, basis=(8, 2, 2), lut_resolution=32).build().stored())}
    c0, r0, c1, r1 = scene_layout(w, h)["relief"]
    train, _ = light_directions(48, 1)
    images = np.stack([render_light_stage(d, (w, h))[r0:r1, c0:c1] for d in train]).astype(np.float32)
    model = fit_relightable(images, train, DynamicTextureConfig(basis=(8, 2, 2))).stored()
    rh, rw = images.shape[1:3]
    plane = image_plane(Camera(intrinsics(float(rw), rw, rh), np.eye(3), np.zeros(3), rw, rh))
    placed = replace(model, mesh=plane.quad())
    models["relightable"] = write_model_glb(folder / "relight.glb", placed, None, plane)
    height = relief_height(rw, rh)
    dmap = height_field_displacement(model.mesh, 0.05 * height / max(float(np.abs(height).max()), 1e-12))
    models["displaced"] = write_displaced_glb(folder / "displaced.glb", dmap)
    models["three-tier"] = write_displaced_glb(folder / "three.glb", dmap, model)
    return models


def measure(browser: Chromium, url: str, camera: Camera, seconds: float, rounds: int) -> dict[str, float]:
    title = browser.load(url, camera.width, camera.height, timeout=300)
    if title != "strata:ready":
        raise RuntimeError(f"{url}: {title}")
    best = {"strata": 0.0, "mean": 0.0}
    frames = {}
    for material in best:  # calibrate: frames for about `seconds`
        browser.evaluate(f"strataSetMaterial({json.dumps(material)})")
        fps = browser.evaluate("strataBench(2)")
        frames[material] = max(2, int(fps * seconds))
    for _ in range(rounds):
        for material in best:
            browser.evaluate(f"strataSetMaterial({json.dumps(material)})")
            best[material] = max(best[material], browser.evaluate(f"strataBench({frames[material]})"))
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", default="640x480", help="canvas size WxH (default 640x480)")
    parser.add_argument("--size", default="256x192", help="light-stage image size WxH (default 256x192)")
    parser.add_argument("--seconds", type=float, default=2.0, help="about this long per timing (default 2)")
    parser.add_argument("--rounds", type=int, default=2, help="alternations of ours and the reference (default 2)")
    parser.add_argument("--json", action="store_true", help="also write bench/out/web_fps.json")
    args = parser.parse_args()
    if find_chromium() is None:
        raise SystemExit("web_fps: chromium not found (apt-get install chromium)")
    fw, fh = (int(v) for v in args.frame.split("x"))
    size = tuple(int(v) for v in args.size.split("x"))
    rows = []
    with tempfile.TemporaryDirectory(prefix="strata-web-fps-") as tmp, Chromium(timeout=300) as browser:
        folder = Path(tmp)
        models = build_models(folder, size)
        print(f"{browser.evaluate('navigator.userAgent')}")
        renderer = browser.evaluate("(() => { const gl = document.createElement('canvas').getContext('webgl2');"
                                    " const e = gl && gl.getExtension('WEBGL_debug_renderer_info');"
                                    " return gl ? (e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : 'webgl2') :"
                                    " 'no webgl2'; })()")
        print(f"WebGL2: {renderer}; canvas {fw}×{fh}")
        print(f"{'model':15s} {'ours fps':>9s} {'three.js fps':>13s} {'ours ÷ three.js':>16s}")
        for kind, path in models.items():
            site = folder / f"site-{path.stem}"
            if strata(["web", str(path), "-o", str(site)]) != 0:
                raise SystemExit(f"web_fps: strata web failed on {path}")
            camera = framing_camera(load_scene(path), fw, fh)
            with Served(site) as base:
                url = base + "?" + urllib.parse.urlencode({"camera": json.dumps(camera.to_dict())})
                fps = measure(browser, url, camera, args.seconds, args.rounds)
            ratio = fps["strata"] / fps["mean"]
            rows.append({"model": kind, "ours_fps": fps["strata"], "three_fps": fps["mean"], "ratio": ratio})
            print(f"{kind:15s} {fps['strata']:9.2f} {fps['mean']:13.2f} {ratio:16.3f}")
    if args.json:
        OUT.mkdir(exist_ok=True)
        (OUT / "web_fps.json").write_text(json.dumps({"frame": [fw, fh], "webgl": renderer, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
