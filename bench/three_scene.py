"""A Strata model as any three.js app shows it (issue 12): three.js's own GLTFLoader, not Strata's viewer.

    .venv/bin/strata capture ../shared/data/middlebury_dinoSparseRing --threshold 0.19 -o dino.glb --unlit
    .venv/bin/python bench/three_scene.py dino.glb -o docs/images/three_dino_unlit.png [--size 480x360]

The page (headless Chromium, SwiftShader's WebGL2) loads the file with ``GLTFLoader`` from the pinned npm three.js,
so the root node's rotation is applied as every glTF viewer applies it, frames the model's bounding box from the
front (+Z, glTF's forward) and a little above, with the +Y axis up, under a hemisphere light and a sun (a lit
material shades the captured texture again; an unlit one, ``--unlit``, ignores them), and screenshots it. Prints
the material type and the model's box size (x, y, z): a capture that stands is tallest along y when its object
is. Nothing is compared (the picture is for the docs).
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import tempfile
from pathlib import Path

from PIL import Image

from strata.apps.web import copy_gltf_loader, three_folder
from strata.apps.web.chromium import Chromium
from strata.apps.web.server import Served

PAGE = """<!doctype html><meta charset="utf-8"><style>body { margin: 0; background: #000; }</style>
<script type="importmap">{"imports": {"three": "./three.module.js"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "./jsm/loaders/GLTFLoader.js";
const [w, h] = [innerWidth, innerHeight];
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setSize(w, h);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x8fa3bf);
scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 1.5));
const sun = new THREE.DirectionalLight(0xffffff, 2.0);
sun.position.set(1, 2, 1.5);
scene.add(sun);
new GLTFLoader().load("model.glb", (gltf) => {
  scene.add(gltf.scene);
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const size = box.getSize(new THREE.Vector3()), centre = box.getCenter(new THREE.Vector3());
  const camera = new THREE.PerspectiveCamera(35, w / h, 0.01 * size.length(), 100 * size.length());
  camera.position.copy(centre).add(new THREE.Vector3(0, 0.35, 1).multiplyScalar(1.25 * size.length()));
  camera.lookAt(centre);
  renderer.render(scene, camera);
  const materials = [];
  gltf.scene.traverse((o) => { if (o.isMesh) materials.push(o.material.type); });
  document.title = "strata:" + JSON.stringify({ materials, size: size.toArray() });
}, undefined, (e) => { document.title = "strata:error " + e; });
</script>"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="a .glb")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--size", default="480x360", help="WIDTHxHEIGHT")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    three = three_folder()
    with tempfile.TemporaryDirectory() as tmp:
        site = Path(tmp)
        copy_gltf_loader(three, site)
        shutil.copyfile(args.model, site / "model.glb")
        (site / "index.html").write_text(PAGE)
        with Served(site) as base, Chromium(timeout=120) as browser:
            title = browser.load(base, width, height)
            if title.startswith("strata:error"):
                raise SystemExit(f"{args.model}: {title.removeprefix('strata:')}")
            Image.open(io.BytesIO(browser.screenshot(width, height))).convert("RGB").save(args.output)
    seen = json.loads(title.removeprefix("strata:"))
    print(f"{args.model}: {', '.join(seen['materials'])}, box {' × '.join(f'{v:.3g}' for v in seen['size'])} "
          f"(x, y, z); wrote {args.output}")


if __name__ == "__main__":
    main()
