"""Agreement of every GPU technique with the CPU reference (``software``): PSNR of the 8-bit sRGB frames.

Models: the UW buddha relit from a held light (``strata relight build`` on ``../shared/data/
uw_cse455_psmImages/buddha``, its own camera, when the data is there), the procedural glossy sphere (a
view-dependent model, seen from near so granularities differ) and a scene mixing it with Phong-lit and
textured meshes. Each technique is run at every granularity it supports.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from strata.capture.formats import load_capture
from strata.core.camera import intrinsics, look_at
from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.core.mesh import quad, uv_sphere
from strata.eval.relight import psnr, to_surface_frame
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.relightable import fit_relightable
from strata.render.frame_renderer import FrameRenderer
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject, front_camera, single_model_scene
from strata.synthetic.glossy import GlossyModel

SUPPORTED = {"blend": ("object",), "packed": ("object", "vertex"), "single": ("object", "vertex", "pixel")}


def _cases(data: Path) -> list[tuple[str, Scene, object]]:
    cases = []
    buddha = data / "uw_cse455_psmImages" / "buddha"
    if buddha.is_dir():
        capture = load_capture(buddha)
        photos = np.stack([srgb_to_linear(capture.image(i)[..., :3] / 255.0) for i in range(len(capture))])
        lights = to_surface_frame(np.array([light.direction for light in capture.lights]))
        model = fit_relightable(photos[1:].astype(np.float32), lights[1:], DynamicTextureConfig(basis=(6, 2, 2)))
        cases.append((f"buddha (real photos, {photos.shape[2]}×{photos.shape[1]})",
                      single_model_scene(model.stored(), lights[0]), front_camera(model.texture.size)))
    sphere = GlossyModel().build().stored()
    near = look_at([0.0, -1.6, 1.4], [0, 0, 0], [0, 0, 1], intrinsics(200, 320, 240), 320, 240)
    cases.append(("glossy sphere, near camera (320×240)", Scene((SceneObject.dynamic(sphere),)), near))
    texture = np.random.default_rng(0).random((32, 32, 3)).astype(np.float32)
    floor, ball = np.eye(4), np.eye(4)
    floor[:3, :3] *= 3
    floor[2, 3] = -1
    ball[:3, 3] = (1.6, 0.4, -0.4)
    ball[:3, :3] *= 0.6
    mixed = Scene((SceneObject.dynamic(sphere), SceneObject(quad(1, 1), floor, Material(texture=texture)),
                   SceneObject(uv_sphere(), ball, Material((0.7, 0.3, 0.2), specular=0.5))),
                  (DirectionalLight(np.array([0.3, -0.4, 0.866])),))
    cam = look_at([0.5, -4.5, 2.5], [0.4, 0, -0.3], [0, 0, 1], intrinsics(300, 320, 240), 320, 240)
    cases.append(("mixed scene (320×240)", mixed, cam))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    args = parser.parse_args()
    print(f"{'model':40s} {'technique':>9s} {'granularity':>11s} {'PSNR dB':>8s}")
    for name, scene, camera in _cases(args.data):
        for granularity in ("object", "vertex", "pixel"):
            ref = linear_to_srgb8(FrameRenderer("software", granularity).render(scene, camera).colour)
            for technique, grains in SUPPORTED.items():
                if granularity not in grains:
                    continue
                renderer = FrameRenderer(technique, granularity)
                image = linear_to_srgb8(renderer.render(scene, camera).colour)
                renderer.release()
                print(f"{name:40s} {technique:>9s} {granularity:>11s} "
                      f"{psnr(image, ref, np.ones(ref.shape[:2], bool)):8.2f}")


if __name__ == "__main__":
    main()
