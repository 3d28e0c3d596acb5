"""Tomasi–Kanade factorization: known-truth synthetic tracks (noise, outliers, missing entries, weak perspective),
degenerate structure, SFM.json round trip, and the CMU hotel tracks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.capture.factorization import SfmResult, align_similarity, factorize, metric_upgrade, read_sfm, write_sfm
from strata.capture.tracks import Tracks, hotel_tracks
from strata.core.errors import InputError
from strata.eval.structure import structure_error
from strata.synthetic.tracks import synthetic_tracks

HALF = 80.0  # points in a box of ±80 px: RMS radius 80 px
NOISE = 0.5


def synthetic(seed=0, frames=30, points=100, noise=NOISE, scales=None, outliers=0.0, missing=0.0, depth=HALF):
    made = synthetic_tracks(seed, frames, points, noise, scales, outliers, missing, HALF, depth)
    return made.tracks, made.points, made.scales, made.outliers


def test_align_similarity_recovers_a_known_transform():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(50, 3))
    rot = Rotation.random(random_state=4).as_matrix()
    b = 2.5 * a @ rot.T + np.array([1.0, -2.0, 3.0])
    s, r, t = align_similarity(a, b)
    assert s == pytest.approx(2.5) and np.allclose(r, rot) and np.allclose(t, [1, -2, 3])
    mirrored = b * np.array([1, 1, -1])
    s, r, _ = align_similarity(a, mirrored)
    assert np.linalg.det(r) == pytest.approx(1.0)  # proper by default: cannot fit a mirror image exactly
    s, r, t = align_similarity(a, mirrored, allow_reflection=True)
    assert np.linalg.det(r) == pytest.approx(-1.0) and np.allclose(s * a @ r.T + t, mirrored)


def test_noise_free_tracks_are_reproduced_exactly():
    tracks, pts, _, _ = synthetic(noise=0.0)
    res = factorize(tracks)
    assert structure_error(res, pts) < 1e-8
    assert res.orthonormality_error < 1e-8 and res.residual_rms < 1e-6
    x, y = res.project()
    assert np.allclose(x, tracks.x, atol=1e-6) and np.allclose(y, tracks.y, atol=1e-6)
    # The recovered points are the truth up to a rotation (and possibly the depth reversal), at unit scale.
    s, _, _ = align_similarity(res.points, pts, allow_reflection=True)
    assert s == pytest.approx(1.0, abs=1e-8)


def test_gauge_rotations_are_proper_and_first_frame_is_the_world():
    tracks, _, _, _ = synthetic()
    res = factorize(tracks)
    assert np.allclose(res.rotations[0], np.eye(3))
    assert np.allclose(res.rotations @ res.rotations.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(res.rotations), 1.0)
    assert (res.rotations[:, 0, 2] + res.rotations[:, 1, 2]).sum() >= 0  # the depth-sign convention
    assert np.allclose(res.points[res.inliers].mean(0), 0.0, atol=1e-9)
    assert np.all(res.scales == 1.0) and res.model == "orthographic"


def test_noisy_tracks_structure_error_is_on_the_order_of_noise_over_size():
    tracks, pts, _, _ = synthetic()
    res = factorize(tracks)
    err = structure_error(res, pts)
    # measured 0.0023 (noise / RMS radius = 0.00625)
    assert err < 0.8 * NOISE / HALF
    assert res.orthonormality_error < 0.02  # measured 0.0057
    assert 0.42 < res.residual_rms < 0.52  # σ √(1 − dof/entries): measured 0.478
    assert res.inliers.all()
    x, y = res.project()
    rms = np.sqrt(((x - tracks.x) ** 2 + (y - tracks.y) ** 2).sum() / (2 * x.size))
    # residual_rms is over the entries the fit kept: all but a clean tail past 4σ (measured: 2 of 3000)
    assert res.outlier_entries <= 0.002 * x.size
    assert rms == pytest.approx(res.residual_rms, rel=0.01)


def test_outlier_points_robust_versus_plain():
    """5 tracks thrown 20–50 px off in about 60 % of the frames: a track more than half spoilt is dropped, the
    others keep their good entries; either way every point's shape is as good as on clean tracks."""
    clean = structure_error(factorize(synthetic()[0]), synthetic()[1])
    tracks, pts, _, bad = synthetic(outliers=0.05)
    robust = factorize(tracks)
    plain = factorize(tracks, robust=False)
    e_robust, e_plain = structure_error(robust, pts, ~bad), structure_error(plain, pts, ~bad)
    assert e_robust < 1.1 * clean  # measured 0.00231 vs clean 0.00234
    assert structure_error(robust, pts, robust.inliers) < 1.1 * clean  # the kept bad tracks' good entries fit
    assert (~robust.inliers & ~bad).sum() == 0  # measured: none wrongly dropped (3 of the 5 bad ones dropped)
    assert robust.outlier_entries >= 0.5 * 0.6 * tracks.frames * bad.sum()  # measured 152 of about 90 thrown
    assert robust.residual_rms < 0.55
    assert plain.inliers.all()
    assert e_plain > 1.1 * e_robust  # measured 0.00270
    assert plain.residual_rms > 3.0 and plain.orthonormality_error > 5 * robust.orthonormality_error


def test_missing_entries_are_handled():
    full_tracks, pts, _, _ = synthetic()
    clean = structure_error(factorize(full_tracks), pts)
    tracks, pts, _, _ = synthetic(missing=0.2)
    assert (~tracks.visible).mean() == pytest.approx(0.2, abs=0.02)
    res = factorize(tracks)
    err = structure_error(res, pts)
    assert err < 1.3 * clean  # measured 0.00265 vs 0.00234
    assert res.orthonormality_error < 0.02
    x, _ = res.project()
    vis = tracks.visible
    assert np.sqrt(((x - tracks.x)[vis] ** 2).mean()) < 0.55


def test_missing_entries_and_outliers_together():
    tracks, pts, _, bad = synthetic(missing=0.2, outliers=0.05)
    res = factorize(tracks)
    assert structure_error(res, pts, ~bad) < 0.004  # measured 0.00267
    assert structure_error(res, pts, res.inliers) < 0.004
    assert (~res.inliers & ~bad).sum() == 0


def test_weak_perspective_recovers_the_scales_up_to_one_factor():
    tracks, pts, scales, _ = synthetic(scales=(0.7, 1.2))
    res = factorize(tracks, model="weak-perspective")
    ratio = res.scales / scales
    assert ratio.std() / ratio.mean() < 0.005  # measured 0.00075
    assert res.scales[0] == pytest.approx(1.0)
    assert structure_error(res, pts) < 0.8 * NOISE / HALF
    assert res.orthonormality_error < 0.02 and res.residual_rms < 0.52
    ortho = factorize(tracks, model="orthographic")  # the orthographic model cannot explain the zoom
    assert ortho.residual_rms > 3.0 and ortho.orthonormality_error > 0.2
    assert factorize(tracks).model == "weak-perspective"  # and the automatic choice says so


def test_metric_upgrade_undoes_an_affine_mix():
    rng = np.random.default_rng(7)
    rot = Rotation.random(10, random_state=7).as_matrix()
    motion = np.vstack([rot[:, 0], rot[:, 1]])
    mix = rng.normal(size=(3, 3))
    q = metric_upgrade(motion @ np.linalg.inv(mix))
    rows = motion @ np.linalg.inv(mix) @ q
    assert np.allclose((rows ** 2).sum(1), 1.0, atol=1e-10)
    assert np.allclose((rows[:10] * rows[10:]).sum(1), 0.0, atol=1e-10)


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_planar_structure_is_refused(noise):
    tracks, _, _, _ = synthetic(noise=noise, depth=0.0)
    with pytest.raises(InputError, match="planar or collinear") as info:
        factorize(tracks, source="flat.json")
    assert info.value.field == "structure" and info.value.source == "flat.json"


def test_collinear_structure_is_refused():
    rng = np.random.default_rng(0)
    tracks, _, _, _ = synthetic(noise=0.3)
    line = rng.uniform(-80, 80, (tracks.points, 1)) * np.array([[0.6, 0.64, 0.48]])
    rot = Rotation.random(tracks.frames, random_state=1).as_matrix()
    x = rot[:, 0] @ line.T + 250 + rng.normal(0, 0.3, (tracks.frames, tracks.points))
    y = rot[:, 1] @ line.T + 250 + rng.normal(0, 0.3, (tracks.frames, tracks.points))
    with pytest.raises(InputError, match="planar or collinear"):
        factorize(Tracks(x, y, 500, 500))


def test_thin_but_3d_structure_is_accepted():
    tracks, pts, _, _ = synthetic(depth=10.0)  # an 8:1 slab, 10 px thick in depth against 0.5 px noise
    res = factorize(tracks)
    assert structure_error(res, pts) < 0.006  # measured 0.0031
    assert res.orthonormality_error < 0.06  # measured 0.033: the upgrade is less well conditioned


def test_a_frame_seeing_too_few_points_is_refused():
    tracks, _, _, _ = synthetic(points=20)
    x, y = tracks.x.copy(), tracks.y.copy()
    x[4, 3:], y[4, 3:] = np.nan, np.nan
    with pytest.raises(InputError, match="at least 4") as info:
        factorize(Tracks(x, y, 500, 500))
    assert info.value.field == "frames[4]"


def test_unknown_model_is_refused():
    with pytest.raises(InputError, match="orthographic"):
        factorize(synthetic()[0], model="perspective")


def test_sfm_json_round_trip(tmp_path):
    tracks, _, _, _ = synthetic(outliers=0.05, scales=(0.8, 1.1))
    res = factorize(tracks, model="weak-perspective")
    path = write_sfm(tmp_path / "SFM.json", res)
    doc = json.loads(path.read_text())
    assert doc["model"] == "weak-perspective" and len(doc["frames"]) == tracks.frames
    assert set(doc["frames"][0]) == {"R", "t", "scale"} and len(doc["points"]) == tracks.points
    back = read_sfm(path)
    for name in ("points", "rotations", "translations", "scales", "inliers"):
        assert np.array_equal(getattr(back, name), getattr(res, name)), name
    assert back.residual_rms == res.residual_rms and back.model == res.model
    doc["frames"][2]["R"] = [[1, 0], [0, 1]]
    with pytest.raises(InputError, match="R"):
        SfmResult.from_dict(doc)


# --- CMU hotel ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hotel(hotel_dir) -> Tracks:
    return hotel_tracks(hotel_dir / "point_trajectory.mat")


def test_hotel_orthographic(hotel):
    res = factorize(hotel, model="orthographic")
    assert res.points.shape == (491, 3) and res.rotations.shape == (51, 3, 3)
    assert res.residual_rms < 1.0  # measured 0.849 px: the camera zooms ~4 %, which orthography cannot follow
    assert res.orthonormality_error < 0.05  # measured 0.026
    assert 420 <= res.inliers.sum() <= 480  # measured 446: 45 tracks drift by 1 to 40 px RMS
    # The toy house turns about 20 degrees over the 51 frames.
    angle = np.degrees(np.arccos((np.trace(res.rotations[-1]) - 1) / 2))
    assert 15 < angle < 30  # measured 22.3


def test_hotel_weak_perspective_and_plain(hotel):
    res = factorize(hotel, model="weak-perspective")
    assert res.residual_rms < 0.45  # measured 0.340 px
    assert res.orthonormality_error < 0.005  # measured 0.00086
    assert 1.02 < res.scales.max() < 1.06  # measured 1.040
    plain = factorize(hotel, model="orthographic", robust=False)
    assert plain.inliers.all() and plain.residual_rms > 2.0  # measured 2.41: a few tracks drift by 10–40 px


def test_entries_a_tracker_spoils_become_missing_and_their_points_stay():
    """Issue 17: 5 % of the entries thrown 20–50 px off independently (a KLT track jumping for a frame)."""
    clean = structure_error(factorize(synthetic()[0]), synthetic()[1])
    made = synthetic_tracks(0, 30, 100, NOISE, entry_outliers=0.05)
    res = factorize(made.tracks)
    assert res.inliers.all()  # measured: every point kept (before: 81 of 100 dropped, error 2.8 %)
    assert structure_error(res, made.points) < 1.2 * clean  # measured 0.0024 against 0.0023
    assert res.outlier_entries >= made.bad_entries.sum()  # measured 143 flagged of 143 thrown (+ clean 4σ tail)
    assert res.outlier_entries <= made.bad_entries.sum() + 0.002 * made.bad_entries.size


@pytest.mark.parametrize(("scales", "expected"), [(None, "orthographic"), ((0.97, 1.03), "weak-perspective"),
                                                  ((0.7, 1.3), "weak-perspective")])
def test_the_camera_model_is_chosen_by_the_information_criterion(scales, expected):
    for seed in range(3):
        made = synthetic_tracks(seed, 30, 100, NOISE, scales)
        res = factorize(made.tracks)
        assert res.model == expected
        assert structure_error(res, made.points) < 0.8 * NOISE / HALF  # measured 0.0022–0.0028


def test_the_hotel_zooms_so_the_automatic_model_is_weak_perspective(hotel):
    res = factorize(hotel)
    assert res.model == "weak-perspective" and res.residual_rms < 0.45  # measured 0.34 px
