"""The xatlas atlas: one page of non-overlapping charts, texel density as asked, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize
from strata.model.atlas import build_atlas


@pytest.fixture(scope="module")
def blob() -> TriangleMesh:
    mesh = trimesh.creation.icosphere(3)
    mesh.vertices *= 1 + 0.2 * np.sin(3 * mesh.vertices[:, :1])  # not a sphere: charts of different sizes
    return TriangleMesh(mesh.vertices, mesh.faces).validated()


def test_charts_fill_one_page_without_overlap(blob):
    atlas = build_atlas(blob, 256)
    h, w = atlas.size
    assert max(h, w) <= 256 and atlas.charts >= 2 and 0.2 < atlas.utilization <= 1
    assert len(atlas.mesh.faces) == len(blob.faces) and len(atlas.mesh.positions) >= len(blob.positions)
    uv = atlas.mesh.uvs.astype(np.float64)
    assert uv.min() >= 0 and uv.max() <= 1
    # every triangle's texel centres: rasterized one at a time they add up to what all together cover,
    # so no texel belongs to two triangles
    flat = np.column_stack([uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5, np.ones(len(uv))])
    identity = Camera(np.eye(3), np.eye(3), np.zeros(3), w, h)
    together = rasterize(flat, atlas.mesh.faces, identity).mask.sum()
    f = atlas.mesh.faces
    d1, d2 = flat[f[:, 1], :2] - flat[f[:, 0], :2], flat[f[:, 2], :2] - flat[f[:, 0], :2]
    uv_area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]).sum()
    assert together == pytest.approx(uv_area, rel=0.03)
    lo, hi = atlas.stretch_range
    assert 0.5 < lo <= 1 <= hi < 2


def test_a_density_from_the_photos_sets_the_size(blob):
    small, large = build_atlas(blob, 1024, texels_per_unit=20), build_atlas(blob, 1024, texels_per_unit=80)
    assert max(small.size) < max(large.size) <= 1024
    assert large.texels_per_unit == pytest.approx(80, rel=0.35)


def test_too_small_a_texture_for_the_charts_is_refused(blob):
    with pytest.raises(InputError, match=r"--texture: texture: the atlas (has|of) \d+ charts"):
        build_atlas(blob, 16)
