"""Pyramidal KLT tracking with the forward–backward check: synthetic sequences with known motion, and the CMU
hotel sequence against its provided KLT tracks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from strata.capture.tracking import (
    TrackingConfig,
    frame_files,
    open_frames,
    propose_features,
    to_grey,
    track,
    track_detailed,
)
from strata.capture.tracks import hotel_tracks
from strata.core.errors import InputError

W, H = 320, 240


@pytest.fixture(scope="module")
def texture() -> np.ndarray:
    """A smooth random texture larger than the frames, so warped frames never see its border."""
    rng = np.random.default_rng(1)
    big = cv2.GaussianBlur(rng.random((480, 560)).astype(np.float32), (0, 0), 2.0)
    return ((big - big.min()) / (big.max() - big.min()) * 255).astype(np.uint8)


def sequence(texture: np.ndarray, n: int, step=(0.37, -0.23), degrees: float = 0.0):
    """Frames moved by ``step`` px and rotated by ``degrees`` about the centre per frame, and the 3×3 maps from
    frame-0 pixels to frame-k pixels."""
    to_frame0 = np.array([[1.0, 0, -120], [0, 1, -120], [0, 0, 1]])
    frames, maps = [], []
    for k in range(n):
        a = np.deg2rad(degrees * k)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        centre = np.array([W / 2, H / 2])
        m = np.eye(3)
        m[:2, :2], m[:2, 2] = rot, centre - rot @ centre + np.asarray(step) * k
        frames.append(cv2.warpAffine(texture, (m @ to_frame0)[:2], (W, H), flags=cv2.INTER_CUBIC))
        maps.append(m)
    return frames, maps


def truth(maps: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    """M×N×2 true positions of frame-0 ``points``."""
    return np.stack([points @ m[:2, :2].T + m[:2, 2] for m in maps])


def errors(tracks, true: np.ndarray) -> np.ndarray:
    return np.hypot(tracks.x - true[..., 0], tracks.y - true[..., 1])


def interior(margin: int = 30) -> np.ndarray:
    mask = np.zeros((H, W), dtype=bool)
    mask[margin:-margin, margin:-margin] = True
    return mask


def test_translation_is_tracked_to_a_few_hundredths_of_a_pixel(texture):
    frames, maps = sequence(texture, 12)
    points = propose_features(frames[0], TrackingConfig(max_features=150), interior())
    assert len(points) == 150
    result = track_detailed(frames, points)
    err = errors(result.tracks, truth(maps, points))
    assert result.tracks.visible.all()
    # measured: median 0.044 px, max 0.069 px over 11 steps of (0.37, -0.23) px; median fb error 0.0002 px
    assert np.median(err[1:]) < 0.08 and err.max() < 0.15
    assert result.median_fb_error < 0.005
    assert (result.tracks.width, result.tracks.height) == (W, H)


def test_rotation_and_translation_stay_within_a_fifth_of_a_pixel(texture):
    frames, maps = sequence(texture, 10, degrees=0.25)
    points = propose_features(frames[0], TrackingConfig(max_features=200), interior())
    tracks = track(frames, points)
    err = errors(tracks, truth(maps, points))
    assert tracks.visible.all()
    # measured: median 0.074 px, 90th percentile 0.136 px at frame 9, max 0.24 px (drift grows with rotation)
    assert np.median(err[-1]) < 0.12 and np.percentile(err[-1], 90) < 0.22 and err.max() < 0.4


def test_colour_frames_and_a_callable_give_the_same_tracks(texture):
    frames, _ = sequence(texture, 6)
    points = propose_features(frames[0], TrackingConfig(max_features=40), interior())
    grey = track(frames, points)
    colour = [np.repeat(f[:, :, None], 3, axis=2) for f in frames]
    by_call = track(lambda i: colour[i], points, count=len(colour))
    np.testing.assert_allclose(by_call.x, grey.x, atol=1e-4)
    np.testing.assert_allclose(by_call.y, grey.y, atol=1e-4)
    assert to_grey(colour[0]).shape == (H, W)


def test_a_point_that_leaves_the_image_is_lost_and_stays_lost(texture):
    frames, maps = sequence(texture, 16, step=(3.1, 0.4))
    points = np.array([[W - 30.0, 120.0], [W / 2, 100.0], [60.0, 140.0], [100.0, 60.0]])
    tracks = track(frames, points)
    true = truth(maps, points)
    outside = true[:, 0, 0] > W - 1
    assert outside.any()
    first_out = int(np.argmax(outside))
    vis = tracks.visible[:, 0]
    lost_at = int(np.argmin(vis))
    assert not vis[lost_at:].any() and np.isnan(tracks.x[lost_at:, 0]).all()  # once lost, lost for good
    assert lost_at <= first_out  # never reported outside the image
    assert lost_at >= first_out - 2  # tracked up to the edge (measured: lost at the first frame it is outside)
    # measured: under 0.05 px while the window is inside, 0.23 and 0.29 px in the last two frames (x 314.8, 317.9)
    assert np.abs(tracks.x[:lost_at, 0] - true[:lost_at, 0, 0]).max() < 0.5
    assert np.abs(tracks.x[:first_out - 3, 0] - true[:first_out - 3, 0, 0]).max() < 0.1
    assert tracks.visible[:, 1:].all()  # the others stay in view and are kept


def test_an_occluded_point_fails_the_forward_backward_check(texture):
    frames, maps = sequence(texture, 10)
    points = propose_features(frames[0], TrackingConfig(max_features=60), interior(40))
    true = truth(maps, points)
    victim, k = 0, 5
    rng = np.random.default_rng(7)
    occluder = cv2.GaussianBlur(rng.random((31, 31)).astype(np.float32), (0, 0), 2.0)
    occluder = ((occluder - occluder.min()) / np.ptp(occluder) * 255).astype(np.uint8)
    cx, cy = np.round(true[k, victim]).astype(int)
    for f in frames[k:]:  # a static patch covers the point from frame k on
        f[cy - 15:cy + 16, cx - 15:cx + 16] = occluder
    covered = (np.abs(true[k:, :, 0] - cx).max(axis=0) < 26) & (np.abs(true[k:, :, 1] - cy).max(axis=0) < 26)
    result = track_detailed(frames, points)
    vis = result.tracks.visible
    assert vis[:k, victim].all() and not vis[k:, victim].any()
    assert vis[:, ~covered].all()  # points away from the patch are unaffected
    # the same step without the forward–backward check: LK still reports status 1 for the point, and puts it
    # somewhere wrong — the check is what catches it
    loose = track_detailed(frames, points, TrackingConfig(fb_threshold=np.inf)).tracks
    assert loose.visible[k, victim]
    assert np.hypot(*(np.array([loose.x[k, victim], loose.y[k, victim]]) - true[k, victim])) > 1.0


def test_points_outside_the_first_frame_are_refused(texture):
    frames, _ = sequence(texture, 3)
    with pytest.raises(InputError, match="outside"):
        track(frames, np.array([[10.0, 10.0], [W + 1.0, 5.0]]))


def test_frame_files_sort_by_the_number_in_the_name(tmp_path):
    for k in (10, 2, 1, 0, 100):
        cv2.imwrite(str(tmp_path / f"hotel.seq{k}.png"), np.zeros((4, 4), np.uint8))
    (tmp_path / "notes.txt").write_text("x")
    assert [p.name for p in frame_files(tmp_path)] == [f"hotel.seq{k}.png" for k in (0, 1, 2, 10, 100)]
    source = open_frames(tmp_path, 1, 4)
    assert source.count == 3 and source.files[0].endswith("seq1.png") and source.frame(2).shape == (4, 4)


def test_a_video_is_tracked_like_its_frames(texture, tmp_path):
    frames, _ = sequence(texture, 8)
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H), isColor=True)
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()
    source = open_frames(path)
    assert source.count == 8
    points = propose_features(frames[0], TrackingConfig(max_features=50), interior())
    from_video = track(source.frame, points, count=source.count)
    direct = track(frames, points)
    assert from_video.visible.sum() >= 0.9 * direct.visible.sum()
    both = from_video.visible & direct.visible
    assert np.median(np.hypot(from_video.x - direct.x, from_video.y - direct.y)[both]) < 0.1  # JPEG noise




def test_hotel_matches_the_provided_klt_tracks(hotel_dir):
    data = hotel_dir
    ref = hotel_tracks(data / "point_trajectory.mat")
    source = open_frames(data / "hotel", 0, ref.frames)
    result = track_detailed(source.frame, np.c_[ref.x[0], ref.y[0]], count=source.count, files=source.files)
    tracks = result.tracks
    dist = np.hypot(tracks.x - ref.x, tracks.y - ref.y)
    median = np.nanmedian(dist, axis=1)
    p90 = np.nanpercentile(dist, 90, axis=1)
    survive = int(tracks.visible[-1].sum())
    print(f"\nhotel: {survive}/{ref.points} survive to frame {ref.frames - 1}; median fb {result.median_fb_error:.4f}")
    for f in (1, 10, 25, 50):
        print(f"frame {f}: median {median[f]:.3f} px, 90th percentile {p90[f]:.3f} px")
    # measured: 480/491 survive; median 0.11/0.50/1.00/1.85 px and 90th percentile 0.26/1.21/2.22/3.99 px at
    # frames 1/10/25/50 (both trackers drift; one step from the provided positions agrees to 0.06-0.15 px)
    assert survive >= 460
    assert median[1] < 0.2 and p90[1] < 0.4
    assert median[10] < 0.8 and median[50] < 2.8 and p90[50] < 6.0
    assert tracks.files[-1].endswith("hotel.seq50.png")
