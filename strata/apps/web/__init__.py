"""The web viewer (issue 14): a self-contained static site showing a Strata model in a browser.

:func:`build_site` writes into a folder: ``index.html``, the model as ``model.glb``, the viewer's own scripts and
WebGL2 shaders (the ``*.js`` / ``*.glsl`` files beside this module) and three.js (``vendor/three/``: the pinned
npm package's ES-module build, its OrbitControls and its LICENSE). Nothing is fetched from the network at
view time. three.js comes from ``web/node_modules/three`` (``make web``: ``npm ci`` in ``web/``, pinned by
``web/package-lock.json``), or from the folder ``$STRATA_THREE`` names; see docs/web.md.

The page reads the .glb itself (``glb.js``: chunks, accessors, and the PNGs decoded by hand so that the planes'
bytes and the 16-bit heights reach the shaders unchanged), draws the dynamic texture with the single-pass shader
(``dynamic.frag``, a port of ``strata/render/gpu/single.frag``) at pixel granularity, casts displacement through
tetrahedra (``displacement.frag``) or, for one rectangle, over the plane (``planar.frag``; both share
``raycast.glsl``), and takes the page contract of docs/web.md: ``?camera=`` (one cameras.json entry, URL-encoded
JSON), ``?light=x,y,z`` (world direction) and ``?technique=tetra|planar``.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from strata.core.errors import InputError

THREE_VERSION = "0.187.0"  # must equal web/package.json's pin
HERE = Path(__file__).resolve().parent
REPO_WEB = HERE.parents[2] / "web"
SITE_FILES = ("index.html", "viewer.js", "glb.js", "camera.js", "dynamic.glsl", "dynamic.vert", "dynamic.frag",
              "displacement.vert", "displacement.frag", "raycast.glsl", "planar.vert", "planar.frag")
THREE_FILES = ("build/three.module.js", "build/three.core.js", "examples/jsm/controls/OrbitControls.js", "LICENSE")
# three.js's own glTF loader and what it imports, for pages that open a model as any three.js app does
GLTF_LOADER_FILES = ("build/three.module.js", "build/three.core.js", "examples/jsm/loaders/GLTFLoader.js",
                     "examples/jsm/utils/BufferGeometryUtils.js", "examples/jsm/utils/SkeletonUtils.js")


def three_folder() -> Path:
    """The installed three.js npm package (``$STRATA_THREE`` or ``web/node_modules/three``), checked to be the
    pinned version; InputError with the one line that says how to install it."""
    env = os.environ.get("STRATA_THREE")
    folder = Path(env) if env else REPO_WEB / "node_modules" / "three"
    where = "$STRATA_THREE" if env else "three.js"
    try:
        version = json.loads((folder / "package.json").read_text()).get("version")
    except (OSError, ValueError):
        raise InputError(where, "three", f"not found at {folder}: run `make web` (npm ci in web/) or set "
                         "STRATA_THREE to an installed three package") from None
    if version != THREE_VERSION:
        raise InputError(where, "three", f"{folder} holds three {version}, the viewer is pinned to {THREE_VERSION}: "
                         "run `make web`")
    missing = [name for name in THREE_FILES if not (folder / name).is_file()]
    if missing:
        raise InputError(where, "three", f"{folder} lacks {', '.join(missing)}: run `make web`")
    return folder


def build_site(model: Path, site: Path, three: Path) -> None:
    """Write the site into the (new, empty) folder ``site``: the page, the viewer, three.js and ``model``."""
    for name in SITE_FILES:
        shutil.copyfile(HERE / name, site / name)
    vendor = site / "vendor" / "three"
    vendor.mkdir(parents=True)
    for name in THREE_FILES:
        shutil.copyfile(three / name, vendor / Path(name).name)
    shutil.copyfile(model, site / "model.glb")


def copy_gltf_loader(three: Path, site: Path) -> None:
    """Copy :data:`GLTF_LOADER_FILES` into ``site``: ``three.module.js`` (import map ``"three"``) beside
    ``jsm/loaders/GLTFLoader.js`` and the ``jsm/utils/`` its relative imports name."""
    for name in GLTF_LOADER_FILES:
        target = site / name.removeprefix("build/").removeprefix("examples/")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(three / name, target)
