"""The ceiling a visual hull puts on any texture: each held-out photo warped onto the hull and drawn back from
its own camera (an oracle texture made from the very photo it is scored against).

On ``nerf_synthetic_lego_train`` (hull from the 80 views not held out; every 5th view held out; defaults of
``strata capture``), it prints the masked PSNR of each of the first ``--views`` held-out views. It prints it
twice: over the whole silhouette, and over the pixels whose hull texel the photo itself saw.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from strata.capture.formats import load_capture
from strata.core.colour import linear_to_srgb8
from strata.core.profile import StageLog
from strata.eval.relight import psnr
from strata.model.atlas import build_atlas
from strata.model.capture_model import CaptureConfig, capture_mesh
from strata.model.texture_warp import texels_per_unit_of, warp_views
from strata.render.scene import Material, Scene, SceneObject
from strata.render.software import render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared" / "data" / "nerf_synthetic_lego_train")
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--texture", type=int, default=CaptureConfig.texture)
    args = parser.parse_args()
    cap = load_capture(args.data)
    held = np.arange(0, len(cap), 5)
    train = np.setdiff1d(np.arange(len(cap)), held)
    masks = cap.all_masks()
    cams = [cap.cameras[i] for i in train]
    mesh = capture_mesh(cams, [masks[i] for i in train], CaptureConfig(), StageLog())
    lo, hi = mesh.bounds()
    atlas = build_atlas(mesh, args.texture, texels_per_unit_of(cams, (lo + hi) / 2))
    print(f"hull of {len(train)} views, {len(mesh.faces)} faces; {atlas.summary()}")
    for i in held[:args.views]:
        own = warp_views(lambda _, i=i: cap.image(i)[..., :3], [masks[i]], [cap.cameras[i]], atlas.mesh, atlas.size,
                         atlas.texels_per_unit)
        obj = SceneObject(atlas.mesh, material=Material((1, 1, 1), own.textures[0], ambient=1, diffuse=0))
        image = linear_to_srgb8(render(Scene((obj,)), cap.cameras[i]).colour)
        seen = masks[i] & (image.max(axis=2) > 0)
        print(f"{cap.cameras[i].name}: {psnr(image, cap.image(i)[..., :3], masks[i]):.2f} dB in the silhouette, "
              f"{psnr(image, cap.image(i)[..., :3], seen):.2f} dB where its texel saw the photo "
              f"({seen.sum() / masks[i].sum():.3f} of it)")


if __name__ == "__main__":
    main()
