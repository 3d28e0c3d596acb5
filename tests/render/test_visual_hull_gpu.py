"""The live GPU visual hull (issue 16, part 3) against the marching-intersections hull of the same masks."""

from __future__ import annotations

import numpy as np
import pytest

from strata.capture.bbox import silhouette_bbox
from strata.capture.hull import HullConfig, visual_hull
from strata.core.camera import intrinsics, look_at
from strata.core.rasterize import rasterize
from strata.render.gpu.visual_hull import GpuVisualHull
from strata.synthetic.turntable import render_view, turntable_cameras

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def capture():
    cams = turntable_cameras(24, (240, 180))
    masks = [render_view(c)[:, :, 3] >= 128 for c in cams]
    box = silhouette_bbox(cams, masks)
    mesh = visual_hull(cams, masks, HullConfig(resolution=192, bbox=box)).mesh
    gpu = GpuVisualHull(cams, masks, box)
    yield cams, masks, box, mesh, gpu
    gpu.release()


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def _mesh_mask(mesh, camera):
    return rasterize(mesh.positions, mesh.faces, camera).face >= 0


def test_in_the_input_views_the_gpu_hull_agrees_with_the_marching_intersections_hull(capture):
    cams, masks, _, mesh, gpu = capture
    ious = [_iou(np.isfinite(gpu.render(c).depth), _mesh_mask(mesh, c)) for c in cams[::4]]
    print("IoU against the MI hull in input views:", np.round(ious, 4))
    assert min(ious) >= 0.98  # the target; measured 0.995–0.997
    assert min(_iou(np.isfinite(gpu.render(c).depth), m) for c, m in zip(cams[::4], masks[::4], strict=True)) >= 0.98


def test_from_a_new_view_its_silhouette_and_depth_match_the_mesh(capture):
    _, _, _, mesh, gpu = capture
    camera = look_at(np.array([1.5, -2.0, 1.6]), np.zeros(3), np.array([0.0, 0.0, 1.0]), intrinsics(200.0, 200, 160),
                     200, 160)
    frame = gpu.render(camera)
    raster = rasterize(mesh.positions, mesh.faces, camera)
    both = np.isfinite(frame.depth) & (raster.face >= 0)
    assert _iou(np.isfinite(frame.depth), raster.face >= 0) >= 0.97
    relative = np.abs(frame.depth[both] - raster.depth[both]) / raster.depth[both]
    assert np.percentile(relative, 95) < 0.01  # the ray-cast surface is the mesh's within 1 % of the depth
    assert frame.colour[both].min() > 0.1 and np.isfinite(frame.colour).all()


def test_turning_views_off_only_grows_the_hull(capture):
    cams, _, _, _, gpu = capture
    camera = look_at(np.array([0.3, -0.4, 3.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), intrinsics(200.0, 200, 160),
                     200, 160)  # from above: what the ring's views carve between them shows
    all_views = gpu.render(camera)
    enabled = np.ones(len(cams), bool)
    enabled[::2] = False
    half = gpu.render(camera, enabled)
    every, fewer = np.isfinite(all_views.depth), np.isfinite(half.depth)
    assert (every & ~fewer).sum() == 0 and (fewer & ~every).sum() > 0
    assert (half.depth[every] <= all_views.depth[every] * (1 + 1e-5)).all()  # a larger hull is nearer, never farther
    box = np.isfinite(gpu.render(camera, np.zeros(len(cams), bool)).depth)  # no view carves: the whole box
    assert (every & ~box).sum() == 0 and box.sum() > every.sum()
