"""The textured model of an orthographic reconstruction: triangulated points wearing a view-dependent dynamic
texture (thesis §6.1.1, Fig. 6.2–6.3).

**Mesh.** The reconstructed points X_p are the vertices. Their triangles are the Delaunay triangulation of
each point's mean image position over the frames (:mod:`strata.model.triangulation`). The same mean
positions, scaled into an S×S' texture that keeps about one texel per image pixel, are the texture
coordinates.

**Warping.** Each frame f is warped into texture space triangle by triangle. A texel with barycentrics b in
triangle (a, b, c) takes the frame at Σ bᵢ xᵢ(f), where xᵢ(f) = s_f R_f[:2] Xᵢ + t_f is the vertex's
reprojection. That is the affine map of the triangle onto its image, and it also covers frames where a
vertex was lost. A triangle is seen in frame f when its image keeps the orientation it has in the texture
(it has not turned its back), with weight = its image area ÷ its texture area (foreshortening), clipped to
[0, 1].

**Directions.** An orthographic camera looks along R_f[2], so the direction toward it in the model frame is
−R_f[2]. The dynamic texture is fitted over those directions (:mod:`strata.model.view_dependent`). The
model's frame is first turned so that their mean is +z, the centre of the octahedral table
(:func:`facing_frame`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from strata.capture.factorization import SfmResult
from strata.capture.tracks import Tracks
from strata.core.camera import Camera
from strata.core.colour import srgb_to_linear
from strata.core.mesh import TriangleMesh
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.orientation import Orientation, capture_orientation
from strata.model.texture_warp import bilinear_at, surface_map
from strata.model.triangulation import delaunay
from strata.model.view_dependent import fit_view_dependent
from strata.model.view_textures import ViewTextures

MAX_TEXTURE = 1024


def reprojections(result: SfmResult) -> np.ndarray:
    """(M, N, 2) image positions s_f R_f[:2] X + t_f of every point in every frame."""
    return result.scales[:, None, None] * np.einsum("fij,nj->fni", result.rotations[:, :2], result.points) \
        + result.translations[:, None, :]


def sfm_mesh(tracks: Tracks, result: SfmResult, faces: np.ndarray | None = None
             ) -> tuple[TriangleMesh, tuple[int, int], np.ndarray]:
    """The mesh with texture coordinates from the mean positions, the texture size (H, W), and the mean
    positions' offset and scale (pixels → texels)."""
    mean = np.stack([np.nanmean(tracks.x, axis=0), np.nanmean(tracks.y, axis=0)], axis=1)
    faces = delaunay(tracks) if faces is None else faces
    lo, hi = mean.min(axis=0), mean.max(axis=0)
    scale = min(1.0, MAX_TEXTURE / float((hi - lo).max()))
    w, h = (np.ceil((hi - lo) * scale).astype(int) + 4).tolist()
    uv = ((mean - lo) * scale + 2.0) / np.array([w, h])
    mesh = TriangleMesh(result.points, faces, uv.astype(np.float32)).validated("sfm model")
    return mesh, (h, w), np.array([*lo, scale])


def _signed_area(p: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def warp_frames(tracks: Tracks, result: SfmResult, mesh: TriangleMesh, size: tuple[int, int],
                frame: Callable[[int], np.ndarray]) -> ViewTextures:
    """Every frame (``frame(f)``, sRGB 8-bit) warped into the texture, triangle by triangle."""
    h, w = size
    surface = surface_map(mesh, size)
    image_pos = reprojections(result)
    tex_area = _signed_area(mesh.uvs.astype(np.float64) * [w, h], mesh.faces)
    textures = np.zeros((tracks.frames, h * w, 3), np.float32)
    weights = np.zeros((tracks.frames, h * w), np.float32)
    corners = mesh.faces[surface.face]
    for f in range(tracks.frames):
        area = _signed_area(image_pos[f], mesh.faces)
        weight = np.where(np.sign(area) == np.sign(tex_area), np.clip(np.abs(area / tex_area), 0, 1), 0.0)
        xy = np.einsum("ni,nij->nj", surface.bary, image_pos[f][corners])
        pixels = np.asarray(frame(f))
        pixels = np.repeat(pixels[..., None], 3, axis=2) if pixels.ndim == 2 else pixels[..., :3]
        fh, fw = pixels.shape[:2]
        inside = (xy[:, 0] >= 0) & (xy[:, 0] <= fw - 1) & (xy[:, 1] >= 0) & (xy[:, 1] <= fh - 1)
        linear = srgb_to_linear(pixels / 255.0).astype(np.float32)
        textures[f, surface.texel] = bilinear_at(linear, xy[:, 0], xy[:, 1])
        weights[f, surface.texel] = np.where(inside, weight[surface.face], 0.0)
    directions = -result.rotations[:, 2]
    return ViewTextures(textures.reshape(tracks.frames, h, w, 3), weights.reshape(tracks.frames, h, w),
                        directions / np.linalg.norm(directions, axis=1, keepdims=True), tracks.files)


def facing_frame(result: SfmResult) -> SfmResult:
    """The same reconstruction in a world frame turned so that the frames' mean direction toward the camera is
    +z. The octahedral direction table is finest and seamless around +z, its centre, and folds near −z, its
    corners. A camera path that ran near −z was looked up across the folds: training frames came back up to
    9 dB worse than the flat texture on the hotel."""
    mean = -result.rotations[:, 2].mean(axis=0)
    mean /= np.linalg.norm(mean)
    turn, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [mean])
    q = turn.as_matrix()  # world → new world
    return replace(result, points=result.points @ q.T, rotations=result.rotations @ q.T)


def inlier_part(tracks: Tracks, result: SfmResult) -> tuple[Tracks, SfmResult]:
    """The tracks and the reconstruction without the points the factorization rejected as outliers."""
    keep = np.flatnonzero(result.inliers)
    return tracks.subset(keep), replace(result, points=result.points[keep], inliers=result.inliers[keep])


def build_sfm_model(tracks: Tracks, result: SfmResult, frame: Callable[[int], np.ndarray],
                    basis: tuple[int, int, int] = (8, 2, 2), faces: np.ndarray | None = None) -> DynamicModel:
    """The view-dependent model of a reconstruction from its frames (``frame(f)`` sRGB 8-bit, grey or RGB).
    Outlier points are left out unless ``faces`` (over all points) is given."""
    result = facing_frame(result)
    if faces is None:
        tracks, result = inlier_part(tracks, result)
    mesh, size, _ = sfm_mesh(tracks, result, faces)
    views = warp_frames(tracks, result, mesh, size, frame)
    k = tuple(min(b, tracks.frames - 1) for b in basis)
    return fit_view_dependent(views, mesh, DynamicTextureConfig(basis=k)).stored()


def sfm_orientation(result: SfmResult, width: int, height: int) -> Orientation:
    """Which way is up in the model :func:`build_sfm_model` writes (its :func:`facing_frame`), from the
    frames' image axes (:mod:`strata.model.orientation`), so the model file stands it up in glTF viewers."""
    facing = facing_frame(result)
    cameras = [orthographic_camera(r, t, s, width, height)
               for r, t, s in zip(facing.rotations, facing.translations, facing.scales, strict=True)]
    return capture_orientation(cameras, facing.points[facing.inliers].mean(axis=0))


def orthographic_camera(rotation: np.ndarray, translation: np.ndarray, scale: float, width: int, height: int,
                        distance: float = 1e6, name: str = "") -> Camera:
    """A pinhole camera that images like the scaled orthographic camera x = s R[:2] X + t: it sits ``distance``
    back along the viewing axis with focal length s·distance, so a point at depth z images off by the factor
    1/(1 + z/distance), under 0.05 px for the hotel's 200-unit points."""
    K = np.array([[scale * distance, 0.0, translation[0]], [0.0, scale * distance, translation[1]], [0.0, 0.0, 1.0]])
    return Camera(K, np.asarray(rotation, np.float64), np.array([0.0, 0.0, distance]), width, height, name)
