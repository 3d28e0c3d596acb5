"""Benchmark: the relief route (issue 15) — a three-tier relief against the DT-only model at held-out lights.

For each data set the lights are split into training and held-out ones; from the training photos
:func:`strata.model.relief.build_relief` makes the three-tier model (robust photometric-stereo normals, their
height as the projective displacement over the image plane, the relightable texture of the photos over it,
re-fitted to the ``software-tetra`` caster's look-ups at the capture's view) and
:func:`strata.model.relightable.fit_relightable_report` the DT-only model on the flat quad
(what ``strata relight build`` writes), both with the automatic basis (≤ 9 B/px). Each held-out light is then
rendered from the capture's own camera — the three-tier model by the CPU tetrahedral caster
(``software-tetra``), the DT-only one by ``software`` — and scored against its photo (masked PSNR, sRGB 8-bit).
The target: three-tier ≥ DT-only − 0.3 dB.

Sets: the UW buddha and gray (``--uw``: 12 lights, every 3rd held out, inside the object mask), SynthRTI
Object1 materials (``--synthrti``, ``--materials``: fit on ``Dome``'s 49 lights, score ``Test``'s 20, the whole
image). Each row also gives bytes per photo pixel: the appearance's planes (``B/px``, the same fit for both)
and each .glb as written (``3-file``: with the displacement's 16-bit height, normal map and base mesh;
``DT-file``).
``--pictures DIR`` also writes the buddha relit at three held-out lights from its camera and seen from a
grazing view (three-tier | DT-only).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from relight_validation import synthrti_material

from strata.capture.formats import load_capture
from strata.capture.lit_capture import fixed_camera
from strata.core.camera import look_at
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.images import write_png
from strata.eval.relight import psnr, to_surface_frame
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.model.image_plane import image_plane, legacy_image_plane
from strata.model.relief import build_relief
from strata.model.relightable import fit_relightable_report
from strata.render.displacement_raycast import SoftwareTetra
from strata.render.frame_renderer import FrameRenderer
from strata.render.preview import contact_sheet
from strata.render.scene import DirectionalLight, Scene, SceneObject

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def models(photos: np.ndarray, lights: np.ndarray, plane, mask):
    """(three-tier scene object, DT-only scene object) fitted to sRGB ``photos`` under surface-frame lights."""
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    relief = build_relief(linear, lights, plane, mask, caster=SoftwareTetra())
    flat = fit_relightable_report(linear, lights, basis="auto")[0]
    flat = SceneObject.dynamic(replace(flat.stored(), mesh=plane.quad()), plane.transform)
    three = SceneObject.displaced(relief.displacement, plane.transform, appearance=relief.appearance)
    return three, flat, relief


def file_bytes(three: SceneObject, flat: SceneObject, plane) -> tuple[int, int]:
    """The sizes of the three-tier and the DT-only .glb as written."""
    with tempfile.TemporaryDirectory() as tmp:
        a = write_displaced_glb(Path(tmp) / "three.glb", three.displacement, three.model, plane=plane)
        b = write_model_glb(Path(tmp) / "flat.glb", flat.model, plane=plane)
        return a.stat().st_size, b.stat().st_size


def render(obj: SceneObject, technique: str, light_surface: np.ndarray, plane, camera) -> np.ndarray:
    renderer = FrameRenderer(technique)
    try:
        world = plane.rotation @ light_surface  # surface frame → world (docs/conventions.md)
        frame = renderer.render(Scene((obj,), (DirectionalLight(world / np.linalg.norm(world)),)), camera)
    finally:
        renderer.release()
    return linear_to_srgb8(frame.colour)


def score(name: str, photos, lights, train, test, plane, mask) -> tuple[float, float, object, object, object]:
    three, flat, relief = models(photos[train], lights[train], plane, mask)
    a = [psnr(render(three, "software-tetra", lights[j], plane, plane.camera), photos[j], mask) for j in test]
    b = [psnr(render(flat, "software", lights[j], plane, plane.camera), photos[j], mask) for j in test]
    pixels = photos.shape[1] * photos.shape[2]
    sizes = np.array(file_bytes(three, flat, plane)) / pixels
    print(f"{name:28s} {len(train):3d} {len(test):3d} {np.mean(a):10.2f} {np.mean(b):9.2f} "
          f"{np.mean(a) - np.mean(b):+7.2f} {relief.report.bytes_per_pixel:6.2f} {sizes[0]:6.2f} {sizes[1]:6.2f}"
          f"   height {relief.height_texels[relief.normals.valid].min():.1f} … "
          f"{relief.height_texels[relief.normals.valid].max():.1f} texels", flush=True)
    return float(np.mean(a)), float(np.mean(b)), three, flat, relief


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uw", type=Path, default=DATA / "uw_cse455_psmImages")
    parser.add_argument("--synthrti", type=Path, default=DATA / "synthrti_single_object1")
    parser.add_argument("--materials", default="1,2,3,4,5,6,7,8")
    parser.add_argument("--pictures", type=Path, default=None, metavar="DIR")
    args = parser.parse_args()
    print(f"{'set':28s} {'fit':>3s} {'out':>3s} {'three-tier':>10s} {'DT only':>9s} {'diff':>7s} {'B/px':>6s} "
          f"{'3-file':>6s} {'DT-file':>6s}   (held-out PSNR dB; appearance B/px; .glb bytes / pixel)")
    for obj in ("buddha", "gray"):
        if not (args.uw / obj).is_dir():
            continue
        capture = load_capture(args.uw / obj)
        photos = np.stack([capture.image(i)[..., :3] for i in range(len(capture))])
        lights = to_surface_frame(np.array([light.direction for light in capture.lights]))
        mask = capture.mask(0)
        test = np.arange(2, len(photos), 3)
        train = np.setdiff1d(np.arange(len(photos)), test)
        plane = image_plane(fixed_camera(capture))
        _, _, three, flat, _ = score(f"UW {obj}", photos, lights, train, test, plane, mask)
        if obj == "buddha" and args.pictures is not None:
            args.pictures.mkdir(parents=True, exist_ok=True)
            grazing = look_at(plane.camera.centre + plane.rotation @ np.array([0.0, -1.2, -0.35]) * plane.depth,
                              plane.translation, plane.rotation @ np.array([0.0, 0.0, 1.0]), plane.camera.K,
                              plane.camera.width, plane.camera.height)
            tiles = [photos[j] for j in test[:3]]
            tiles += [render(three, "software-tetra", lights[j], plane, plane.camera) for j in test[:3]]
            tiles += [render(flat, "software", lights[j], plane, plane.camera) for j in test[:3]]
            tiles += [render(three, "software-tetra", lights[j], plane, grazing) for j in test[:3]]
            write_png(args.pictures / "relief_buddha.png", contact_sheet(tiles, cols=3))
            print(f"  wrote {args.pictures / 'relief_buddha.png'} (rows: photo, three-tier, DT only, grazing view)")
    if args.synthrti.is_dir():
        for k in (int(v) for v in args.materials.split(",")):
            photos, lights, n = synthrti_material(args.synthrti, k)
            plane = legacy_image_plane(photos.shape[1:3])  # SynthRTI's .lp folders carry no camera
            mask = np.ones(photos.shape[1:3], bool)
            score(f"SynthRTI material{k}", photos, lights, np.arange(n), np.arange(n, len(photos)), plane, mask)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
