"""The textured model of an orthographic reconstruction: warped frames, and held-out frames of the CMU hotel."""

from __future__ import annotations

import numpy as np
import pytest

from strata.capture.factorization import factorize
from strata.capture.tracks import hotel_tracks
from strata.core.colour import linear_to_srgb8
from strata.core.images import read_image
from strata.eval.relight import psnr
from strata.model.sfm_model import (
    facing_frame,
    inlier_part,
    orthographic_camera,
    reprojections,
    sfm_mesh,
    warp_frames,
)
from strata.model.view_dependent import fit_view_dependent, flat_model
from strata.model.view_textures import ViewTextures
from strata.render.scene import Scene, SceneObject
from strata.render.software import render


@pytest.fixture(scope="module")
def hotel(hotel_dir):
    tracks = hotel_tracks(hotel_dir / "point_trajectory.mat")
    tracks, result = inlier_part(tracks, facing_frame(factorize(tracks, model="weak-perspective")))
    frames = [np.repeat(read_image(hotel_dir / "hotel" / f"hotel.seq{f}.png"), 3, axis=2) for f in range(51)]
    mesh, size, _ = sfm_mesh(tracks, result)
    return tracks, result, frames, mesh, warp_frames(tracks, result, mesh, size, lambda f: frames[f])


def test_the_orthographic_camera_images_like_the_reconstruction(hotel):
    tracks, result, *_ = hotel
    cam = orthographic_camera(result.rotations[30], result.translations[30], result.scales[30], 512, 480)
    pixels, _ = cam.project(result.points)
    np.testing.assert_allclose(pixels, reprojections(result)[30], atol=0.05)
    assert np.nanmedian(np.hypot(*(pixels - np.stack([tracks.x[30], tracks.y[30]], 1)).T)) < 0.5


def test_held_out_frames_dt_beats_the_flat_texture(hotel):
    _, result, frames, mesh, views = hotel
    held = np.arange(2, 51, 6)
    train = np.setdiff1d(np.arange(51), held)
    sub = ViewTextures(views.textures[train], views.weights[train], views.directions[train])
    scores = {}
    for name, model in (("DT", fit_view_dependent(sub, mesh).stored()), ("flat", flat_model(sub, mesh).stored())):
        values = []
        for f in held:
            cam = orthographic_camera(result.rotations[f], result.translations[f], result.scales[f], 512, 480)
            frame = render(Scene((SceneObject.dynamic(model),)), cam, "object")
            values.append(psnr(linear_to_srgb8(frame.colour), frames[f], frame.mask))
        scores[name] = float(np.mean(values))
    # measured (bench/sfm_hotel.py): DT 43.5 dB, flat 33.8 dB on these 9 frames
    assert scores["flat"] > 29 and scores["DT"] > scores["flat"] + 1.5


def test_the_model_stands_on_the_frames_image_up(hotel_dir):
    """glTF viewers apply the file's root rotation: it must turn the hotel's up (each frame's image −y, the
    camera held level) to +Y."""
    from strata.model.sfm_model import sfm_orientation

    tracks = hotel_tracks(hotel_dir / "point_trajectory.mat")
    result = factorize(tracks)
    orientation = sfm_orientation(result, tracks.width, tracks.height)
    assert orientation.image_axis == "-y" and orientation.up is not None
    image_up = -facing_frame(result).rotations[:, 1]  # the frames' image up in the model's (facing) frame
    heights = image_up @ orientation.rotation.T
    assert np.degrees(np.arccos(np.clip(heights[:, 1], -1, 1))).max() < 15  # measured: within 10° in every frame
