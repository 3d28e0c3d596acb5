"""The GPU displacement ray caster (thesis §5.2.2) against the CPU reference, on llvmpipe or a real GPU."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from fixtures.displacement_maps import PLANAR_SCALE, RADIUS, bumps, sphere_map, walls_through_the_camera

from strata.core.camera import intrinsics, look_at
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import DisplacementMap, face_ranges
from strata.render.displacement_raycast import raycast_displaced, raycast_planar
from strata.render.displacement_volume import INTERACTIVE, RaycastOptions
from strata.render.gpu.context import UnsupportedTechnique
from strata.render.gpu.displacement_raycast import GpuDisplacement, one_ring

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def caster():
    try:
        g = GpuDisplacement()
    except UnsupportedTechnique as exc:  # no GL 4.3 context on this machine
        pytest.skip(f"no OpenGL context: {exc}")
    yield g
    g.release()


def _rect() -> np.ndarray:
    """The planar test's 2 × 1.5 rectangle turned 20° about z (local (u, v, w) → world)."""
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    rect = np.eye(4)
    rect[:3, 0] = 2.0 * np.array([c, s, 0])
    rect[:3, 1] = 1.5 * np.array([-s, c, 0])
    rect[:3, 3] = [-1.0, -0.7, 0.0]
    return rect


def _grazing_camera(rect: np.ndarray, width: int = 240, height: int = 160):
    centre = rect[:3, :3] @ [0.5, 0.5, 0.0] + rect[:3, 3]
    eye = centre + 3.2 * np.array([0.15, -np.cos(np.radians(12)), np.sin(np.radians(12))])
    return look_at(eye, centre, [0, 0, 1], intrinsics(300 * width / 240, width, height), width, height)


def _planar_map(quads: int = 8) -> DisplacementMap:
    """The bumps over the rectangle as a displacement map on a quads × quads grid (unit normals along w)."""
    rect = _rect()
    g = np.linspace(0.0, 1.0, quads + 1)
    uu, vv = np.meshgrid(g, g)
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    pos = np.column_stack([uv, np.zeros(len(uv))]) @ rect[:3, :3].T + rect[:3, 3]
    idx = np.arange(len(uv)).reshape(quads + 1, quads + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    normals = np.tile([0.0, 0.0, 1.0], (len(uv), 1))
    base = TriangleMesh(pos.astype(np.float32), faces.astype(np.int32), uv.astype(np.float32),
                        normals.astype(np.float32))
    height = (PLANAR_SCALE * bumps(128)).astype(np.float32)
    up = np.broadcast_to(np.array([0, 0, 1], np.float32), (*height.shape, 3)).copy()
    return DisplacementMap(base, height, up, face_ranges(base, height))


@pytest.fixture(scope="module")
def sphere():
    dmap = sphere_map(2, 256)
    camera = look_at([0.6, -3.2, 1.4], [0, 0, 0], [0, 0, 1], intrinsics(220, 200, 150), 200, 150)
    return dmap, camera


def _compare(gpu, cpu, size: float) -> tuple[float, np.ndarray, float]:
    """Mask agreement, |Δz| / size over pixels both hit, fraction of those with the same base triangle."""
    both = gpu.mask & cpu.mask
    return (float((gpu.mask == cpu.mask).mean()), np.abs(gpu.depth[both] - cpu.depth[both]) / size,
            float((gpu.face[both] == cpu.face[both]).mean()))


@pytest.mark.parametrize("options", [RaycastOptions(samples=48), RaycastOptions(samples=24, tight=True),
                                     RaycastOptions(variable=True, samples_per_texel=1.0, tight=True)],
                         ids=["full", "tight", "variable"])
def test_sphere_matches_the_cpu_reference(caster, sphere, options):
    dmap, camera = sphere
    cpu = raycast_displaced(dmap, camera, options=options)
    gpu = caster.render(dmap, camera, options)
    agree, err, same_face = _compare(gpu, cpu, RADIUS)
    assert gpu.mask.sum() > 10000
    assert agree >= 0.999
    assert np.median(err) < 2e-6 and np.percentile(err, 99) < 1e-5 and err.max() < 1e-4  # measured 2e-7 / 9e-7
    assert same_face > 0.995
    both = gpu.mask & cpu.mask
    assert np.abs(gpu.uv[both] - cpu.uv[both]).max() < 1e-4
    assert np.median((gpu.normal[both] * cpu.normal[both]).sum(-1)) > 0.99999
    assert (gpu.face[~gpu.mask] == -1).all() and np.isinf(gpu.depth[~gpu.mask]).all()


def test_sphere_under_an_object_transform(caster, sphere):
    dmap, camera = sphere
    shift = np.eye(4)
    shift[:3, :3] = trimesh.transformations.rotation_matrix(0.7, [0, 0, 1])[:3, :3]
    shift[:3, 3] = [0.0, 1.5, 0.0]
    options = RaycastOptions(samples=32)
    cpu = raycast_displaced(dmap, camera, transform=shift, options=options)
    gpu = caster.render(dmap, camera, options, transform=shift)
    agree, err, _ = _compare(gpu, cpu, RADIUS)
    assert gpu.mask.sum() > 1000 and agree >= 0.999
    assert np.median(err) < 2e-6 and np.percentile(err, 99) < 1e-5


@pytest.mark.parametrize("tight", [False, True], ids=["full", "tight"])
def test_planar_bumps_mesh_matches_the_cpu_reference(caster, tight):
    dmap = _planar_map()
    camera = _grazing_camera(_rect())
    options = RaycastOptions(samples=64, tight=tight)
    cpu = raycast_displaced(dmap, camera, options=options)
    gpu = caster.render(dmap, camera, options)
    agree, err, _ = _compare(gpu, cpu, float(np.linalg.norm([2.0, 1.5, PLANAR_SCALE])))
    assert gpu.mask.sum() > 5000
    assert agree >= 0.99
    assert np.median(err) < 2e-6 and np.percentile(err, 99) < 1e-4


def test_camera_inside_the_displacement_volume(caster):
    """From inside a prism the first tetrahedron has no entry face: its exit face must do the search."""
    rect = _rect()
    eye = rect[:3, :3] @ [0.5, 0.1, 0.24] + rect[:3, 3]  # above the relief (0.226 there), below s = 0.25
    at = rect[:3, :3] @ [0.5, 0.9, 0.05] + rect[:3, 3]
    camera = look_at(eye, at, [0, 0, 1], intrinsics(120, 160, 120), 160, 120)
    dmap = _planar_map()
    options = RaycastOptions(samples=64)
    cpu = raycast_displaced(dmap, camera, options=options)
    gpu = caster.render(dmap, camera, options)
    agree, err, _ = _compare(gpu, cpu, float(np.linalg.norm([2.0, 1.5, PLANAR_SCALE])))
    assert cpu.mask.sum() > 10000
    assert agree >= 0.99 and np.percentile(err, 99) < 1e-4  # measured 1.0 and 5e-8


def test_planar_rectangle_matches_raycast_planar(caster):
    rect = _rect()
    camera = _grazing_camera(rect)
    height = bumps(128)
    cpu = raycast_planar(height, PLANAR_SCALE, rect, camera, n_samples=96)
    gpu = caster.render_planar(height, PLANAR_SCALE, rect, camera, n_samples=96)
    agree, err, same_face = _compare(gpu, cpu, float(np.linalg.norm([2.0, 1.5, PLANAR_SCALE])))
    assert gpu.mask.sum() > 5000
    assert agree >= 0.99 and same_face == 1.0
    assert np.median(err) < 2e-6 and np.percentile(err, 99) < 1e-4
    both = gpu.mask & cpu.mask
    assert np.median((gpu.normal[both] * cpu.normal[both]).sum(-1)) > 0.99999


def test_tight_volumes_cut_the_rasterized_work(caster, sphere):
    """Tight volumes give the same surface: nearly the same pixels and depths as full ones."""
    dmap, camera = sphere
    full = caster.render(dmap, camera, RaycastOptions(samples=48))
    tight = caster.render(dmap, camera, RaycastOptions(samples=48, tight=True))
    agree, err, _ = _compare(full, tight, RADIUS)
    assert agree >= 0.995 and np.median(err) < 1e-4


def test_exact_mode_is_refused(caster, sphere):
    dmap, camera = sphere
    with pytest.raises(ValueError, match="exact"):
        caster.render(dmap, camera, RaycastOptions(exact=True))


# -- the performance options of §5.4 -----------------------------------------------------------------------


@pytest.mark.parametrize("tight", [False, True], ids=["full", "tight"])
def test_early_z_never_changes_the_image(caster, sphere, tight):
    """The prism-bottom pre-pass culls only segments that start behind a camera-facing prism bottom, which on
    a closed, watertight, non-self-intersecting volume lie behind a hit already: the same frame to the bit."""
    dmap, camera = sphere
    plain = caster.render(dmap, camera, RaycastOptions(samples=32, tight=tight))
    early = caster.render(dmap, camera, RaycastOptions(samples=32, tight=tight, early_z=True))
    assert plain.mask.sum() > 10000
    np.testing.assert_array_equal(early.depth, plain.depth)
    np.testing.assert_array_equal(early.face, plain.face)
    np.testing.assert_array_equal(early.uv, plain.uv)


@pytest.mark.parametrize("tight", [False, True], ids=["full", "tight"])
def test_early_z_on_an_open_grid_at_grazing_view(caster, tight):
    """Full volumes share their walls, so the open grid is exact too; tight ones have per-prism maps that differ
    on a shared wall, and a grazing ray can slip through such a crack below the surface to a prism bottom: it
    then only loses a hit (measured 2 of 5881 pixels), never gains or moves one."""
    dmap, camera = _planar_map(), _grazing_camera(_rect())
    plain = caster.render(dmap, camera, RaycastOptions(samples=32, tight=tight))
    early = caster.render(dmap, camera, RaycastOptions(samples=32, tight=tight, early_z=True))
    kept = early.mask
    assert plain.mask.sum() > 5000 and not (kept & ~plain.mask).any()
    np.testing.assert_array_equal(early.depth[kept], plain.depth[kept])
    lost = (plain.mask & ~kept).sum()
    assert lost == 0 if not tight else lost <= 5e-3 * plain.mask.sum()


def test_sorted_tetrahedra_give_the_same_image(caster, sphere):
    dmap, camera = sphere
    plain = caster.render(dmap, camera, RaycastOptions(tight=True, variable=True))
    for options in (RaycastOptions(tight=True, variable=True, sort=True),
                    RaycastOptions(tight=True, variable=True, sort=True, early_z=True)):
        ordered = caster.render(dmap, camera, options)
        np.testing.assert_array_equal(ordered.mask, plain.mask)
        both = plain.mask
        assert np.abs(ordered.depth[both] - plain.depth[both]).max() < 1e-6
        assert (ordered.face[both] == plain.face[both]).mean() > 0.999


def test_silhouette_only_keeps_the_silhouette_and_bumps_the_interior(caster, sphere):
    dmap, camera = sphere
    full = caster.render(dmap, camera, RaycastOptions(tight=True, variable=True))
    options = RaycastOptions(tight=True, variable=True, silhouette_only=True)
    frame = caster.render(dmap, camera, options)
    iou = (frame.mask & full.mask).sum() / (frame.mask | full.mask).sum()
    assert iou >= 0.99  # measured 0.994 (threshold 0.3) on this coarse 320-face sphere
    bump = caster._bump().render(dmap, camera, steps=0)
    silhouette = caster._silhouette_faces(dmap.base, camera.centre, options.silhouette_threshold)
    marched = one_ring(dmap.base.faces, silhouette)
    assert 0.1 < silhouette.mean() <= marched.mean() < 0.9
    interior = bump.mask & ~marched[np.maximum(bump.face, 0)]
    assert interior.sum() > 3000
    same = frame.depth[interior] == bump.depth[interior]  # the base surface, not the displaced one
    assert same.mean() > 0.99  # measured 1.0
    assert (frame.face[interior][same] == bump.face[interior][same]).all()
    assert (np.abs(full.depth[interior] - bump.depth[interior]) > 1e-4).mean() > 0.5  # the two do differ
    with pytest.raises(ValueError, match="transform"):
        caster.render(dmap, camera, options, transform=np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="silhouette_threshold"):
        RaycastOptions(silhouette_threshold=1.5)


def test_a_ray_lying_in_a_face_two_tetrahedra_share_is_not_missed(caster):
    """As the CPU reference (its test's relief: 184 pixels missed before), and a grid seen from straight above a
    grid line, the centre column's rays in the walls there (51 of the CPU's 1271 pixels missed before; 3 still
    are, lone pixels off that column: float32 and the rasterizer, not a face the ray lies in)."""
    dmap, camera = walls_through_the_camera()
    assert caster.render(dmap, camera, INTERACTIVE).mask.all()
    grid = _planar_map()
    centre = _rect()[:3, :3] @ [0.5, 0.5, 0.0] + _rect()[:3, 3]
    above = look_at(centre + np.array([0.0, 0.0, 3.0]), centre, _rect()[:3, 1], intrinsics(60.0, 65, 65), 65, 65)
    cpu, gpu = raycast_displaced(grid, above, options=INTERACTIVE), caster.render(grid, above, INTERACTIVE)
    assert cpu.mask.sum() > 1000 and not (gpu.mask & ~cpu.mask).any() and (cpu.mask & ~gpu.mask).sum() <= 5
