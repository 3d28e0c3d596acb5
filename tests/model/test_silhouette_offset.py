"""The decimated surface offset to fit the silhouettes: exact on a shrunk sphere, a no-op on a fitting mesh, and
on lego a better fit in views it was not chosen from."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from strata.capture.formats import load_capture
from strata.capture.hull import HullConfig, visual_hull
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh, uv_sphere
from strata.core.rasterize import rasterize
from strata.model.silhouette_offset import offset_to_silhouettes, outline_weights, symmetric_difference
from strata.model.simplify import decimate
from strata.synthetic.textured_object import dented_box_sdf, ring_cameras, sdf_mesh


def test_a_shrunk_sphere_is_moved_back_onto_its_silhouettes(sphere_views):
    cams, _ = sphere_views
    truth = uv_sphere(1.0, 24, 48)
    masks = [rasterize(truth.positions, truth.faces, c).mask for c in cams]
    shrunk = TriangleMesh(truth.positions * 0.97, truth.faces)
    fit = offset_to_silhouettes(shrunk, cams, masks, spacing=0.06)  # 0.03 is half a spacing: a candidate
    assert fit.offset == 0.5
    assert fit.after < 0.02 * fit.before
    # the vertices the views' outlines pass through come back onto the sphere
    w = outline_weights(shrunk, cams)
    radius = np.linalg.norm(fit.mesh.positions, axis=1)
    assert (w == 1).mean() > 0.8 and np.abs(radius[w == 1] - 1.0).max() < 1e-3  # nearly all: a sphere is outline
    # masks drawn 3 px wider than the object, as a conservative recipe makes them: fitted with that margin
    disk = np.hypot(*np.mgrid[-3:4, -3:4]) <= 3
    wide = [ndimage.binary_dilation(m, disk) for m in masks]
    assert offset_to_silhouettes(shrunk, cams, wide, spacing=0.06, margin=3).offset == 0.5
    assert offset_to_silhouettes(shrunk, cams, wide, spacing=0.06).offset > 1.0  # without it, it fits the margin too


def test_a_grown_sphere_is_pulled_in_onto_its_silhouettes(sphere_views):
    cams, _ = sphere_views
    truth = uv_sphere(1.0, 24, 48)
    masks = [rasterize(truth.positions, truth.faces, c).mask for c in cams]
    grown = TriangleMesh(truth.positions * 1.03, truth.faces)
    fit = offset_to_silhouettes(grown, cams, masks, spacing=0.06)  # no outward candidate beats 0: it goes inward
    assert fit.offset == -0.5
    assert fit.after < 0.05 * fit.before
    w = outline_weights(grown, cams)
    assert np.abs(np.linalg.norm(fit.mesh.positions, axis=1)[w == 1] - 1.0).max() < 1e-3


def test_only_vertices_on_some_views_outline_are_moved():
    box = sdf_mesh(dented_box_sdf, [-0.7, -0.7, -0.5], [0.7, 0.7, 0.5], 48)
    cams = ring_cameras(24, (160, 160), (60.0, 30.0, -30.0))
    w = outline_weights(box, cams)
    p = box.positions
    bowl = (np.hypot(p[:, 0], p[:, 1]) < 0.25) & (p[:, 2] < 0.29)  # the bowl no silhouette shows
    rims = (np.abs(np.abs(p[:, 0]) - 0.5) < 0.02) & (np.abs(np.abs(p[:, 1]) - 0.5) < 0.02)  # the vertical edges
    assert bowl.sum() > 20 and (w[bowl] == 0).all()
    assert rims.sum() > 20 and (w[rims] == 1).all()
    assert ((w >= 0) & (w <= 1)).all()


def test_a_mesh_that_fits_stays_as_it_is(sphere_views):
    cams, _ = sphere_views
    mesh = uv_sphere(1.0, 16, 32)
    masks = [rasterize(mesh.positions, mesh.faces, c).mask for c in cams]
    fit = offset_to_silhouettes(mesh, cams, masks, spacing=0.02)
    assert fit.offset == 0 and fit.mesh is mesh and fit.before == fit.after == 0


def test_a_given_offset_is_applied_and_checked(sphere_views):
    cams, masks = sphere_views
    mesh = uv_sphere(1.0, 16, 32)
    moved = offset_to_silhouettes(mesh, cams, masks, spacing=0.1, offset=1.0, outline=False).mesh
    assert np.abs(np.median(np.linalg.norm(moved.positions, axis=1)) - 1.1) < 1e-3
    inward = offset_to_silhouettes(mesh, cams, masks, spacing=0.1, offset=-1.0, outline=False).mesh
    assert np.abs(np.median(np.linalg.norm(inward.positions, axis=1)) - 0.9) < 1e-3
    with pytest.raises(InputError, match="--offset"):
        offset_to_silhouettes(mesh, cams, masks, spacing=0.1, offset=-4.5)
    with pytest.raises(InputError, match="masks for"):
        offset_to_silhouettes(mesh, cams, masks[:-1], spacing=0.1)
    with pytest.raises(InputError, match="mask margin"):
        offset_to_silhouettes(mesh, cams, masks, spacing=0.1, margin=-1)
    with pytest.raises(InputError, match="grid spacing"):
        offset_to_silhouettes(mesh, cams, masks, spacing=float("nan"))


def test_on_lego_the_offset_chosen_from_some_views_fits_the_others_better(lego_dir):
    capture = load_capture(lego_dir)
    masks = capture.all_masks()
    train, test = np.arange(0, len(capture), 2), np.arange(1, len(capture), 10)
    cams = [capture.cameras[i] for i in train]
    hull = visual_hull(cams, [masks[i] for i in train], HullConfig(resolution=128))
    mesh = TriangleMesh(*decimate(hull.mesh.positions, hull.mesh.faces, 5000))
    lo, hi = hull.mesh.bounds()
    fit = offset_to_silhouettes(mesh, cams, [masks[i] for i in train], float((hi - lo).max()) / 127)
    assert fit.offset > 0 and fit.after < fit.before
    held_cams, held_masks = [capture.cameras[i] for i in test], [masks[i] for i in test]
    before, after = symmetric_difference(mesh, held_cams, held_masks), symmetric_difference(fit.mesh, held_cams,
                                                                                             held_masks)
    assert after < 0.9 * before
