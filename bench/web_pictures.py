"""Pictures: each kind of model in headless Chromium beside ``strata render``'s CPU reference, with the PSNR
(issue 14's "screenshots of each kind of model beside the software reference").

The four models of ``bench/web_fps.py`` (view-dependent sphere, relightable relief, displaced relief, three
tiers) are each written with ``strata web``, opened with ``?camera=`` a framing view and ``?light=`` an oblique
light, screenshotted when the title says ``strata:ready``, and drawn by ``strata render --technique software``
(``software-tetra`` for the displaced ones) from the same camera and light. Writes one PNG, a row per model:
page | reference | 8 × |difference|, and prints the PSNR over the pixels either picture covers.

Needs chromium and the pinned three.js (``make web``).
"""

from __future__ import annotations

import argparse
import io
import json
import tempfile
import urllib.parse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from web_fps import build_models

from strata.apps.web.chromium import Chromium, find_chromium
from strata.apps.web.server import Served
from strata.cli import main as strata
from strata.eval.relight import psnr
from strata.exchange.scene_file import load_scene
from strata.render.scene import framing_camera

LIGHT = (0.4, -0.5, 0.77)  # world frame, toward the light (as strata render --light)
TECHNIQUES = {"displaced": "software-tetra", "three-tier": "software-tetra"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", default="240x180", help="canvas size WxH (default 240x180)")
    parser.add_argument("-o", "--output", type=Path,
                        default=Path(__file__).resolve().parent / "out" / "web_pictures.png")
    args = parser.parse_args()
    if find_chromium() is None:
        raise SystemExit("web_pictures: chromium not found (apt-get install chromium)")
    fw, fh = (int(v) for v in args.frame.split("x"))
    rows = []
    light = ",".join(f"{v:.6g}" for v in np.asarray(LIGHT) / np.linalg.norm(LIGHT))
    with tempfile.TemporaryDirectory(prefix="strata-web-pictures-") as tmp, Chromium(timeout=300) as browser:
        folder = Path(tmp)
        for kind, path in build_models(folder, (256, 192)).items():
            site, reference = folder / f"site-{path.stem}", folder / f"ref-{path.stem}"
            camera = framing_camera(load_scene(path), fw, fh)
            (folder / "cameras.json").write_text(json.dumps([camera.to_dict()]))
            if strata(["web", str(path), "-o", str(site)]) != 0 or strata(
                    ["render", str(path), "--cameras", str(folder / "cameras.json"), "-o", str(reference),
                     "--technique", TECHNIQUES.get(kind, "software"), f"--light={light}"]) != 0:
                raise SystemExit(f"web_pictures: strata web or render failed on {path}")
            with Served(site) as base:
                url = base + "?" + urllib.parse.urlencode({"camera": json.dumps(camera.to_dict()), "light": light})
                title = browser.load(url, fw, fh, timeout=300)
                if title != "strata:ready":
                    raise SystemExit(f"web_pictures: {kind}: {title}")
                page = np.asarray(Image.open(io.BytesIO(browser.screenshot(fw, fh))).convert("RGB"))
            ref = np.asarray(Image.open(reference / camera.name).convert("RGB"))
            covered = (page.max(axis=2) > 0) | (ref.max(axis=2) > 0)
            value = psnr(page, ref, covered)
            print(f"{kind:15s} {value:6.2f} dB over {int(covered.sum())} pixels")
            diff = np.clip(8 * np.abs(page.astype(np.int16) - ref.astype(np.int16)), 0, 255).astype(np.uint8)
            rows.append((kind, value, np.concatenate([page, ref, diff], axis=1)))
    sheet = Image.fromarray(np.concatenate([r[2] for r in rows], axis=0))
    draw = ImageDraw.Draw(sheet)
    for k, (kind, value, _) in enumerate(rows):
        draw.text((4, k * fh + 4), f"{kind}: page | strata render | 8x diff   {value:.1f} dB", fill=(255, 255, 0))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.output)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
