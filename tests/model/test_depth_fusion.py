"""Depth-map fusion into the hull: a bowl pressed into a box's top, which no silhouette reveals, is carved out by
the photos, the surface comes closer to the true shape, the silhouettes are kept; and the capture pipeline's
switch and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.capture.hull import HullConfig, visual_hull
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.profile import StageLog
from strata.model.capture_model import CaptureConfig, capture_mesh
from strata.model.depth_fusion import FusionConfig, MVSConfig, fuse, refine_by_stereo
from strata.model.plane_sweep import SweepConfig
from strata.model.simplify import decimate
from strata.synthetic.textured_object import dented_box_sdf, ring_cameras, sdf_mesh, textured_views

CONFIG = MVSConfig(SweepConfig(depth=0.25, steps=32, window=5, neighbours=4, scale=1.0), FusionConfig(resolution=80))


def _samples(mesh: TriangleMesh, n: int = 20000) -> np.ndarray:
    return np.asarray(trimesh.sample.sample_surface(trimesh.Trimesh(mesh.positions, mesh.faces, process=False), n,
                                                    seed=0)[0])


def _in_bowl(p: np.ndarray) -> np.ndarray:
    return (np.hypot(p[:, 0], p[:, 1]) < 0.3) & (p[:, 2] > 0.0)


@pytest.fixture(scope="module")
def dented():
    truth = sdf_mesh(dented_box_sdf, [-0.7, -0.7, -0.5], [0.7, 0.7, 0.5], 80)
    cameras = ring_cameras(18, (112, 112), (60.0, 30.0, -30.0))
    images = textured_views(truth, cameras)
    masks = [im[..., 3] > 0 for im in images]
    hull = visual_hull(cameras, masks, HullConfig(resolution=80)).mesh
    v, f = decimate(hull.positions, hull.faces, 8000)
    return cameras, images, masks, TriangleMesh(v, f)


def test_fusion_carves_the_bowl_the_hull_fills(dented):
    cameras, images, masks, hull = dented
    log = StageLog()
    refined, full = refine_by_stereo(hull, lambda i: images[i][..., :3], masks, cameras, 8000, CONFIG, log)
    assert len(full.faces) >= len(refined.faces)
    assert set(log.stages) == {"sweep", "fuse", "sweep 2", "fuse 2", "simplify"}  # two rounds by default
    assert len(refined.faces) <= 8000
    before, after = _samples(hull), _samples(refined)
    e_before, e_after = np.abs(dented_box_sdf(before)), np.abs(dented_box_sdf(after))
    # The hull lies flat over the bowl (0.2 deep at its centre); the carved surface goes down into it.
    assert e_before[_in_bowl(before)].mean() > 0.1
    assert e_after[_in_bowl(after)].mean() < 0.25 * e_before[_in_bowl(before)].mean()
    assert e_after.mean() < 0.75 * e_before.mean()
    # Nothing the silhouettes show is carved away: the refined mesh still covers each mask (up to the blurred
    # voxel surface's rounding, about a voxel ≈ a pixel here, at the silhouette's edges).
    from strata.core.rasterize import rasterize

    for cam, mask in zip(cameras[::5], masks[::5], strict=True):
        covered = rasterize(refined.positions, refined.faces, cam).mask
        assert (covered & mask).sum() / mask.sum() > 0.95


def test_a_second_round_from_the_carved_surface_follows_the_bowl_closer(dented):
    # The first sweep's windows lie on the hull's tangent planes, flat over the bowl; the second round's on the
    # carved surface's, with occlusions from it (measured: mean error in the bowl 0.0127 → 0.0035).
    from dataclasses import replace

    cameras, images, masks, hull = dented
    errors = []
    for rounds in (1, 2):
        _, full = refine_by_stereo(hull, lambda i: images[i][..., :3], masks, cameras, 8000,
                                   replace(CONFIG, rounds=rounds))
        p = _samples(full)
        errors.append(np.abs(dented_box_sdf(p))[_in_bowl(p)].mean())
    print(f"mean error in the bowl: one round {errors[0]:.4f}, two {errors[1]:.4f}")
    assert errors[1] < 0.5 * errors[0]


def test_rounds_are_checked(dented):
    from dataclasses import replace

    cameras, images, masks, hull = dented
    with pytest.raises(InputError, match="rounds"):
        refine_by_stereo(hull, lambda i: images[i][..., :3], masks, cameras, 1000, replace(CONFIG, rounds=0))


def test_without_depths_the_hull_stays(dented):
    cameras, _, masks, hull = dented
    from strata.model.plane_sweep import DepthMap, scaled_camera

    empty = [DepthMap(scaled_camera(c, 0.5)[0], *(np.full((56, 56), np.nan, np.float32),) * 3) for c in cameras]
    fused = fuse(cameras, masks, empty, np.full((len(cameras), 2), -1), hull.bounds(), FusionConfig(resolution=48))
    assert fused.carved == 0.0
    assert fused.kept == 0.0
    lo, hi = fused.mesh.bounds()
    hlo, hhi = hull.bounds()
    assert np.allclose(lo, hlo, atol=0.06) and np.allclose(hi, hhi, atol=0.06)


def test_capture_mesh_switch(dented):
    cameras, images, masks, _ = dented
    with pytest.raises(InputError, match="needs the photos"):
        capture_mesh(cameras, masks, CaptureConfig(resolution=48, faces=2000, mvs=CONFIG), StageLog())
    log = StageLog()
    mesh = capture_mesh(cameras[:6], masks[:6], CaptureConfig(resolution=48, faces=2000, mvs=MVSConfig(
        SweepConfig(steps=8, window=5, neighbours=2, scale=0.5), FusionConfig(resolution=32))), log,
        photos=lambda i: images[i][..., :3])
    assert {"hull", "simplify", "sweep", "fuse", "mvs simplify"} <= set(log.stages)
    assert 0 < len(mesh.faces) <= 2100  # decimation reaches about its target (it keeps the mesh manifold)


@pytest.mark.parametrize("change", [{"resolution": 8}, {"min_free": 0}, {"consistent": -1}, {"agreement": 0.0},
                                    {"margin": -1.0}, {"smooth": float("inf")}])
def test_bad_settings_are_refused(change):
    with pytest.raises(InputError):
        FusionConfig(**change).checked()


def test_bad_inputs_are_refused(dented):
    cameras, images, masks, hull = dented
    with pytest.raises(InputError, match="masks for"):
        refine_by_stereo(hull, lambda i: images[i][..., :3], masks[:3], cameras, 1000, CONFIG)
    with pytest.raises(InputError, match="depth maps"):
        fuse(cameras, masks, [], np.zeros((len(cameras), 1), int), hull.bounds())
    with pytest.raises(InputError, match="bounding box"):
        fuse(cameras[:1], masks[:1], [None], np.zeros((1, 1), int), (np.ones(3), np.zeros(3)))


def test_the_cli_runs_the_stage_by_default_and_its_switch_turns_it_off():
    import argparse

    from strata.cli.capture import add_capture_options, config_of

    parser = argparse.ArgumentParser()
    add_capture_options(parser)
    assert config_of(parser.parse_args([])).mvs == MVSConfig()
    assert config_of(parser.parse_args(["--no-mvs"])).mvs is None
    assert config_of(parser.parse_args(["--mvs"])).mvs == MVSConfig()
    assert MVSConfig().rounds == 2 and MVSConfig().sweep.slanted
    assert config_of(parser.parse_args(["--mvs", "--mvs-rounds", "1", "--mvs-windows", "fronto"])).mvs == \
        MVSConfig(SweepConfig(slanted=False), rounds=1)
    assert CaptureConfig().mvs is None  # the library's default stays the hull alone: callers choose


def test_a_finer_grid_keeps_the_tolerances_in_length_not_in_voxels(dented):
    # The depth maps' noise does not shrink with the voxels. Depths made noisy by about one 80-grid voxel
    # (real matches are that noisy; these synthetic ones are not): with the reference at 80, a 160 grid keeps
    # the 80 grid's tolerances in length and carves as well as the 80 grid does; counted in its own voxels
    # (reference 160, the old rule) they halve, fewer noisy depths agree, and the error grows.
    cameras, images, masks, hull = dented
    from dataclasses import replace

    from strata.model.plane_sweep import prepare, sweep_depths

    photos = lambda i: images[i][..., :3]  # noqa: E731
    inputs = prepare(cameras, photos, hull, CONFIG.sweep)
    clean, _ = sweep_depths(cameras, photos, hull, CONFIG.sweep, None, inputs)
    rng = np.random.default_rng(0)
    voxel = float(np.ptp(np.asarray(hull.bounds()), axis=0).max()) / 79
    depths = [replace(d, depth=(d.depth + rng.normal(0, voxel, d.depth.shape)).astype(np.float32)) for d in clean]

    def error(**fusion) -> float:
        mesh = fuse(cameras, masks, depths, inputs.neighbours, hull.bounds(), FusionConfig(**fusion)).mesh
        return float(np.abs(dented_box_sdf(_samples(mesh))).mean())

    coarse, fine, tightened = error(resolution=80, reference=80), error(resolution=160, reference=80), \
        error(resolution=160, reference=160)
    print(f"mean |sdf|: 80 grid {coarse:.4f}, 160 grid {fine:.4f}, 160 grid with tolerances in its voxels "
          f"{tightened:.4f}")
    assert fine < 1.2 * coarse  # measured 0.0221 against 0.0224
    assert tightened > 1.2 * fine  # measured 0.0362



def _box_and_rod_sdf(p: np.ndarray) -> np.ndarray:
    box = np.max(np.abs(p - [0.0, 0.0, -0.2]) - [0.5, 0.5, 0.2], axis=1)
    rod = np.maximum(np.hypot(p[:, 0] - 0.25, p[:, 1]) - 0.035, np.abs(p[:, 2] - 0.25) - 0.25)  # 0.07 thick
    return np.minimum(box, rod)


def test_a_thin_part_that_bad_depths_carve_is_put_back_where_the_silhouettes_show_it():
    # Depth maps that are right on the box but see straight through the rod (a bad match on a thin part): the
    # rod is carved unless the silhouette restore puts it back, as far as the uncarved hull on the same grid covers
    # it (4 voxels across the rod). Its foot is hidden behind the box in every view, so what is put back does
    # not touch the box: it must be kept all the same. Measured: 0.10 of the hull's coverage without the restore,
    # 0.88 with it (three views must agree), 0.10 with the earlier splatted restore that kept the largest part.
    from strata.core.rasterize import rasterize
    from strata.model.plane_sweep import DepthMap, scaled_camera

    truth = sdf_mesh(_box_and_rod_sdf, [-0.6, -0.6, -0.5], [0.6, 0.6, 0.6], 96)
    cameras = ring_cameras(12, (192, 192), (35.0, 10.0))
    masks = [rasterize(truth.positions, truth.faces, c).mask for c in cameras]
    box = sdf_mesh(lambda p: np.max(np.abs(p - [0.0, 0.0, -0.2]) - [0.5, 0.5, 0.2], axis=1),
                   [-0.6, -0.6, -0.5], [0.6, 0.6, 0.1], 64)
    depths = []
    for cam in cameras:
        scaled = scaled_camera(cam, 0.5)[0]
        seen = rasterize(truth.positions, truth.faces, scaled)
        behind = rasterize(box.positions, box.faces, scaled).depth  # through the rod: the box or nothing
        far = np.where(np.isfinite(behind), behind, seen.depth + 2.0)
        depth = np.where(seen.mask, np.minimum(far, seen.depth + 2.0), np.nan).astype(np.float32)
        depths.append(DepthMap(scaled, depth, depth, depth))
    neighbours = np.full((len(cameras), 2), -1)
    rod = [m & ~rasterize(box.positions, box.faces, c).mask for c, m in zip(cameras, masks, strict=True)]

    def rod_coverage(restore: int, maps=depths) -> int:
        fused = fuse(cameras, masks, maps, neighbours, truth.bounds(),
                     FusionConfig(resolution=64, consistent=0, restore=restore))
        drawn = [rasterize(fused.mesh.positions, fused.mesh.faces, c).mask for c in cameras]
        return sum(int((d & r).sum()) for d, r in zip(drawn, rod, strict=True))

    hull = rod_coverage(0, [DepthMap(d.camera, *(np.full_like(d.depth, np.nan),) * 3) for d in depths])
    without, with_restore = rod_coverage(0) / hull, rod_coverage(FusionConfig.restore) / hull
    print(f"rod silhouette covered, of the hull's: {without:.3f} without the restore, {with_restore:.3f} with it")
    assert without < 0.5
    assert with_restore > 0.8
