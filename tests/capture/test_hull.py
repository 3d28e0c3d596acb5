"""The visual hull front end on the synthetic capture and on real data (lego alpha, dino threshold recipe)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.capture.formats import load_capture
from strata.capture.hull import HullConfig, visual_hull
from strata.capture.segment import threshold_recipe
from strata.core.camera import intrinsics, look_at
from strata.core.errors import InputError
from strata.core.rasterize import rasterize
from strata.eval.silhouette import reprojection_iou
from strata.eval.volume import volume_iou
from strata.synthetic.turntable import render_view, turntable_cameras


@pytest.fixture(scope="module")
def synthetic():
    cams = turntable_cameras(24, (240, 180))
    return cams, [render_view(c)[:, :, 3] >= 128 for c in cams]


def test_mi_and_voxel_agree_and_mi_is_closed(synthetic):
    cams, masks = synthetic
    mi = visual_hull(cams, masks, HullConfig(resolution=160, method="mi"))
    vox = visual_hull(cams, masks, HullConfig(resolution=160, method="voxel"))
    assert trimesh.Trimesh(mi.mesh.positions, mi.mesh.faces, process=False).is_watertight
    assert volume_iou(mi.mesh.positions, mi.mesh.faces, vox.mesh.positions, vox.mesh.faces) >= 0.985
    ious = reprojection_iou(mi.mesh.positions, mi.mesh.faces, cams, masks)
    assert ious.min() > 0.97


@pytest.mark.parametrize("reference_method", ["mi", "voxel"])
def test_mi_is_closer_than_voxel_to_a_fine_hull(synthetic, reference_method):
    """At the same N, MI's exact crossings beat voxel carving's edge midpoints against a 3× finer hull."""
    cams, masks = synthetic
    ref = visual_hull(cams, masks, HullConfig(resolution=240, method=reference_method))
    box = (ref.grid.lo, ref.grid.hi)
    mi = visual_hull(cams, masks, HullConfig(resolution=80, method="mi", bbox=box))
    vox = visual_hull(cams, masks, HullConfig(resolution=80, method="voxel", bbox=box))
    mi_iou = volume_iou(mi.mesh.positions, mi.mesh.faces, ref.mesh.positions, ref.mesh.faces)
    vox_iou = volume_iou(vox.mesh.positions, vox.mesh.faces, ref.mesh.positions, ref.mesh.faces)
    assert mi_iou > vox_iou + 0.003


def test_hull_keeps_the_tunnel_that_the_silhouettes_show(synthetic):
    cams, masks = synthetic
    mi = visual_hull(cams, masks, HullConfig(resolution=128))
    # Looking down the tunnel (along y) one sees through it: the hull's silhouette has a hole at the centre.
    down_tunnel = look_at([0, -4, 0], [0, 0, 0], [0, 0, 1], intrinsics(400, 241, 241), 241, 241)
    silhouette = rasterize(mi.mesh.positions, mi.mesh.faces, down_tunnel).mask
    assert not silhouette[120, 120]
    assert silhouette[120, 120 + 40] and silhouette[120 + 30, 120] and silhouette[120 - 30, 120]


def test_bad_inputs_raise_input_errors(synthetic):
    cams, masks = synthetic
    with pytest.raises(InputError, match="empty"):
        visual_hull(cams, [*masks[:-1], np.zeros_like(masks[0])])
    with pytest.raises(InputError, match="masks for"):
        visual_hull(cams, masks[:-1])
    with pytest.raises(InputError, match="no camera sees"):
        visual_hull(cams, masks, HullConfig(bbox=(np.full(3, 50.0), np.full(3, 51.0))))
    far = [look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], intrinsics(200, 240, 180), 240, 180)]
    with pytest.raises(InputError, match="unbounded"):
        visual_hull(far, [np.ones((180, 240), dtype=bool)])


@pytest.mark.slow
def test_lego_hull_reprojects_onto_every_alpha_mask(lego_dir):
    capture = load_capture(lego_dir)
    masks = capture.all_masks()
    hull = visual_hull(capture.cameras, masks, HullConfig(resolution=192))
    ious = reprojection_iou(hull.mesh.positions, hull.mesh.faces, capture.cameras, masks)
    assert ious.mean() >= 0.97 and ious.min() >= 0.95


@pytest.mark.slow
def test_dino_hull_reprojects_onto_the_recipe_masks(dino_dir):
    capture = load_capture(dino_dir)
    masks = [threshold_recipe(capture.image(i)) for i in range(len(capture))]
    hull = visual_hull(capture.cameras, masks, HullConfig(resolution=192))
    ious = reprojection_iou(hull.mesh.positions, hull.mesh.faces, capture.cameras, masks)
    assert ious.mean() >= 0.97 and ious.min() >= 0.95
