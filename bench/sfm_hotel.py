"""The textured orthographic reconstruction of the CMU hotel: held-out frames, and a novel view.

Weak-perspective factorization of the provided tracks (outlier points dropped); the view-dependent dynamic
texture and the flat texture are built from 42 of the 51 frames. The other 9 (every 6th from frame 2) are
rendered from their recovered cameras and compared with the frames inside the model's silhouette. A novel
view off the camera path (frame 25's camera tilted 8° about the image's horizontal axis, which no frame did)
is written beside frame 25.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from strata.capture.factorization import factorize
from strata.capture.tracks import hotel_tracks
from strata.core.colour import linear_to_srgb8
from strata.core.images import read_image, write_png
from strata.eval.relight import masked_ssim, psnr
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.sfm_model import facing_frame, inlier_part, orthographic_camera, sfm_mesh, warp_frames
from strata.model.view_dependent import fit_view_dependent, flat_model
from strata.model.view_textures import ViewTextures
from strata.render.preview import contact_sheet
from strata.render.scene import Scene, SceneObject
from strata.render.software import render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu_hotel_factorization")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "out" / "hotel_novel_view.png")
    args = parser.parse_args()
    tracks = hotel_tracks(args.data / "point_trajectory.mat")
    full = factorize(tracks, model="weak-perspective")
    tracks, result = inlier_part(tracks, facing_frame(full))
    print(f"{full.model}: {result.points.shape[0]} of {full.points.shape[0]} points kept, residual RMS "
          f"{full.residual_rms:.3f} px, orthonormality error {full.orthonormality_error:.5f}")
    frames = [np.repeat(read_image(args.data / "hotel" / f"hotel.seq{f}.png"), 3, axis=2) for f in range(51)]
    mesh, size, _ = sfm_mesh(tracks, result)
    views = warp_frames(tracks, result, mesh, size, lambda f: frames[f])
    held = np.arange(2, 51, 6)
    train = np.setdiff1d(np.arange(51), held)
    sub = ViewTextures(views.textures[train], views.weights[train], views.directions[train])
    models = {f"DT {'/'.join(map(str, b))}": fit_view_dependent(sub, mesh, DynamicTextureConfig(basis=b)).stored()
              for b in ((4, 1, 1), (8, 2, 2), (16, 4, 4))}
    models["flat"] = flat_model(sub, mesh).stored()
    print(f"{len(mesh.faces)} triangles, texture {size[1]}×{size[0]}; held-out frames {held.tolist()}")
    print(f"  {'method':10s} {'PSNR dB':>8s} {'SSIM':>7s} {'bytes':>9s}")
    for name, model in models.items():
        p, s = [], []
        for f in held:
            cam = orthographic_camera(result.rotations[f], result.translations[f], result.scales[f], 512, 480)
            frame = render(Scene((SceneObject.dynamic(model),)), cam, "object")
            image = linear_to_srgb8(frame.colour)
            p.append(psnr(image, frames[f], frame.mask))
            s.append(masked_ssim(image, frames[f], frame.mask))
        print(f"  {name:10s} {np.mean(p):8.2f} {np.mean(s):7.4f} {model.nbytes():9d}")
    turned = Rotation.from_euler("x", 8, degrees=True).as_matrix() @ result.rotations[25]
    cam = orthographic_camera(turned, result.translations[25], result.scales[25], 512, 480)
    novel = linear_to_srgb8(render(Scene((SceneObject.dynamic(models["DT 8/2/2"]),)), cam, "object").colour)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, contact_sheet([frames[25], novel], cols=2))
    print(f"wrote {args.out} (frame 25 | novel view tilted 8° off the path)")


if __name__ == "__main__":
    main()
