"""View-dependent texture mapping: the baseline that keeps every photo and blends the ones nearest the viewer.

View-dependent texture mapping (Debevec, Taylor & Malik, "Efficient view-dependent image-based rendering with
projective texture-mapping", EGRW 1998) keeps each training view's photo warped into the mesh's texture space
(:class:`~strata.model.view_textures.ViewTextures`) and, at render time, blends the few views whose directions
are closest to the current one. The blending weights here are those of unstructured lumigraph rendering
(Buehler, Bosse, McMillan, Gortler & Cohen, SIGGRAPH 2001), with the angle between directions as the penalty.

**Per pixel.** The mesh is rasterized in world space, X = transform · x (the same rasterizer and the same world
positions as :func:`strata.render.software.render`, so mask and depth are identical). A covered pixel with
visible face (v_0, v_1, v_2) and perspective-correct barycentrics b has texture coordinate uv = Σ b_i uv_i and
model-frame surface point p = Σ b_i x_i. With c the camera centre in the model's frame (c = Rᵀ(C − t)/s for the
similarity X = s R x + t), the viewing direction is d = (c − p)/|c − p|, and view i's angle is
θ_i = ∠(d, d_i) = atan2(|d × d_i|, d · d_i) (arccos(d · d_i), but accurate for small angles).

**Which views count.** View i's confidence at the pixel is its weight map sampled bilinearly,
a_i = Σ_taps β_q w_i[q] (β_q the four bilinear coefficients of :mod:`strata.render.software`: LINEAR,
CLAMP_TO_EDGE, x = u W − ½). The view is *valid* when a_i > 0, i.e. when it saw at least one texel the bilinear
footprint actually uses. Its colour is the confidence-weighted bilinear sample
T_i = Σ_q β_q w_i[q] t_i[q] / a_i: this equals the plain bilinear sample of texture i wherever the footprint's
weights are equal (inside a region the view saw with one confidence, and at every texel centre), and unlike the
plain sample it never blends in the zeros that unseen texels hold, so occlusion boundaries get no dark fringe.

**Blending.** Of the valid views, the k = ``neighbours`` with the smallest θ are used. With θ_t the angle of the
(k+1)-th nearest valid view (π when there are at most k),

    ŵ_i = (1 − θ_i/θ_t) / max(θ_i, ε),    W_i = ŵ_i a_i / Σ_j ŵ_j a_j,    colour = Σ_i W_i T_i,

so a view's weight falls to zero as it becomes the (k+1)-th nearest (the blend is continuous as views enter and
leave the set) and grows without bound as the viewer approaches it. ε = 1e-7 rad: when the nearest view is
within ε (the viewer is on a training view) the views within ε share all the weight, in proportion to a_i —
the limit of the formula as ε → 0; the jump at θ_1 = ε is of relative size ε/θ_2. If every ŵ is zero (the
selected views all tie with θ_t, a measure-zero case) the nearest views share equally. Note Σ W_i T_i =
Σ ŵ_i Σ_q β_q w_i[q] t_i[q] / Σ ŵ_i a_i, which is what the kernel evaluates.

**Fallback.** Where no view is valid the pixel takes the flat texture (:meth:`ViewTextures.flat`, the
per-texel weighted mean, computed only when some pixel needs it), sampled bilinearly; a caller may pass its own
(e.g. hole-filled) fallback texture instead. Pixels no face covers get ``background``.

**Storage** (:func:`vdtm_nbytes`): VDTM keeps every view's texture at 8 bits per channel plus one byte of weight
per texel (an RGBA8 texture per view): m · H · W · 4 bytes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from strata.core.camera import Camera
from strata.core.mesh import TriangleMesh
from strata.core.rasterize import rasterize
from strata.model.view_textures import ViewTextures
from strata.render.frame import Frame
from strata.render.sampling import sample_bilinear, texel_position
from strata.render.scene import SceneObject

EXACT_ANGLE = 1e-7  # ε (radians): within this of a training view, that view alone (with any as close) is used
_CHUNK = 2048  # pixels per parallel work item (each item owns its scratch arrays)


def vdtm_nbytes(views: ViewTextures) -> int:
    """Bytes VDTM keeps: each view's texture as RGB8 plus an 8-bit weight per texel, m · H · W · 4."""
    h, w = views.size
    return len(views) * h * w * 4


@njit(cache=True, inline="always")
def _angle(dx: float, dy: float, dz: float, e: np.ndarray) -> float:
    """∠(d, e) of unit vectors, as atan2(|d × e|, d · e)."""
    cx = dy * e[2] - dz * e[1]
    cy = dz * e[0] - dx * e[2]
    cz = dx * e[1] - dy * e[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), dx * e[0] + dy * e[1] + dz * e[2])


@njit(cache=True, parallel=True)
def _vdtm_kernel(face: np.ndarray, bary: np.ndarray, faces: np.ndarray, positions: np.ndarray, uvs: np.ndarray,
                 centre: np.ndarray, directions: np.ndarray, textures: np.ndarray, weights: np.ndarray,
                 neighbours: int, background: np.ndarray, out: np.ndarray, uv_out: np.ndarray,
                 needs_fallback: np.ndarray) -> None:
    """Blend the views for every pixel: ``out`` (P, 3) colour, ``uv_out`` (P, 2), ``needs_fallback`` (P,)."""
    count_px = face.shape[0]
    m, th, tw = weights.shape
    keep = neighbours + 1
    for chunk in prange((count_px + _CHUNK - 1) // _CHUNK):
        best_dot = np.empty(keep)
        best_view = np.empty(keep, dtype=np.int64)
        best_conf = np.empty(keep)
        theta = np.empty(keep)
        for p in range(chunk * _CHUNK, min((chunk + 1) * _CHUNK, count_px)):
            f = face[p]
            needs_fallback[p] = False
            if f < 0:
                for k in range(3):
                    out[p, k] = background[k]
                uv_out[p, 0] = 0.0
                uv_out[p, 1] = 0.0
                continue
            b1 = float(bary[p, 0])
            b2 = float(bary[p, 1])
            b0 = 1.0 - b1 - b2
            i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
            u = b0 * uvs[i0, 0] + b1 * uvs[i1, 0] + b2 * uvs[i2, 0]
            v = b0 * uvs[i0, 1] + b1 * uvs[i1, 1] + b2 * uvs[i2, 1]
            uv_out[p, 0] = u
            uv_out[p, 1] = v
            dx = centre[0] - (b0 * positions[i0, 0] + b1 * positions[i1, 0] + b2 * positions[i2, 0])
            dy = centre[1] - (b0 * positions[i0, 1] + b1 * positions[i1, 1] + b2 * positions[i2, 1])
            dz = centre[2] - (b0 * positions[i0, 2] + b1 * positions[i1, 2] + b2 * positions[i2, 2])
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx /= length
            dy /= length
            dz /= length
            x0, x1, fx = texel_position(u, tw)
            y0, y1, fy = texel_position(v, th)
            c00 = (1.0 - fx) * (1.0 - fy)
            c01 = fx * (1.0 - fy)
            c10 = (1.0 - fx) * fy
            c11 = fx * fy
            # the `keep` valid views with the largest d·d_i (smallest angle), sorted, nearest first
            found = 0
            for i in range(m):
                dot = dx * directions[i, 0] + dy * directions[i, 1] + dz * directions[i, 2]
                if found == keep and dot <= best_dot[keep - 1]:
                    continue
                conf = (c00 * weights[i, y0, x0] + c01 * weights[i, y0, x1] + c10 * weights[i, y1, x0]
                        + c11 * weights[i, y1, x1])
                if not conf > 0.0:
                    continue
                slot = found if found < keep else keep - 1
                while slot > 0 and best_dot[slot - 1] < dot:
                    best_dot[slot] = best_dot[slot - 1]
                    best_view[slot] = best_view[slot - 1]
                    best_conf[slot] = best_conf[slot - 1]
                    slot -= 1
                best_dot[slot] = dot
                best_view[slot] = i
                best_conf[slot] = conf
                if found < keep:
                    found += 1
            if found == 0:
                needs_fallback[p] = True
                continue
            used = min(found, neighbours)
            for j in range(found):
                theta[j] = _angle(dx, dy, dz, directions[best_view[j]])
            threshold = theta[neighbours] if found == keep else math.pi
            nearest = theta[0]
            for j in range(1, used):
                nearest = min(nearest, theta[j])
            r = 0.0
            g = 0.0
            b = 0.0
            total = 0.0
            for attempt in range(2):
                for j in range(used):
                    if nearest <= EXACT_ANGLE:
                        w = 1.0 if theta[j] <= EXACT_ANGLE else 0.0
                    elif attempt == 0:
                        w = max(1.0 - theta[j] / threshold, 0.0) / theta[j]
                    else:  # every view tied with the threshold: the nearest share equally
                        w = 1.0 if theta[j] <= nearest else 0.0
                    if w == 0.0:
                        continue
                    i = best_view[j]
                    a00 = c00 * weights[i, y0, x0]
                    a01 = c01 * weights[i, y0, x1]
                    a10 = c10 * weights[i, y1, x0]
                    a11 = c11 * weights[i, y1, x1]
                    r += w * (a00 * textures[i, y0, x0, 0] + a01 * textures[i, y0, x1, 0]
                              + a10 * textures[i, y1, x0, 0] + a11 * textures[i, y1, x1, 0])
                    g += w * (a00 * textures[i, y0, x0, 1] + a01 * textures[i, y0, x1, 1]
                              + a10 * textures[i, y1, x0, 1] + a11 * textures[i, y1, x1, 1])
                    b += w * (a00 * textures[i, y0, x0, 2] + a01 * textures[i, y0, x1, 2]
                              + a10 * textures[i, y1, x0, 2] + a11 * textures[i, y1, x1, 2])
                    total += w * best_conf[j]
                if total > 0.0:
                    break
            out[p, 0] = r / total
            out[p, 1] = g / total
            out[p, 2] = b / total


def render_vdtm(mesh: TriangleMesh, views: ViewTextures, camera: Camera, transform: np.ndarray | None = None,
                neighbours: int = 3, background: tuple[float, float, float] = (0.0, 0.0, 0.0),
                fallback: np.ndarray | None = None) -> Frame:
    """Render ``mesh`` textured by blending its ``views`` nearest ``camera`` (see the module docstring).

    ``transform``: 4×4 similarity model → world (identity if None). ``neighbours``: views blended per pixel.
    ``fallback``: the h×w×3 linear RGB texture for texels no view saw (default: ``views.flat()``'s mean).
    """
    if mesh.uvs is None:
        raise ValueError("view-dependent texture mapping needs a mesh with texture coordinates")
    if neighbours < 1:
        raise ValueError(f"neighbours must be at least 1, got {neighbours}")
    textures = np.ascontiguousarray(views.textures, dtype=np.float32)
    weights = np.ascontiguousarray(views.weights, dtype=np.float32)
    directions = np.ascontiguousarray(views.directions, dtype=np.float64)
    if textures.ndim != 4 or textures.shape[3] != 3 or weights.shape != textures.shape[:3] or len(textures) == 0:
        raise ValueError(f"expected textures (m, H, W, 3) and weights (m, H, W), got {textures.shape} and "
                         f"{weights.shape}")
    if directions.shape != (len(textures), 3):
        raise ValueError(f"expected directions ({len(textures)}, 3), got {directions.shape}")
    obj = SceneObject(mesh, np.eye(4) if transform is None else np.asarray(transform, np.float64))
    raster = rasterize(obj.world_positions(), mesh.faces, camera)
    count = camera.height * camera.width
    colour = np.empty((count, 3), dtype=np.float32)
    uv = np.empty((count, 2), dtype=np.float64)
    needs_fallback = np.empty(count, dtype=np.bool_)
    _vdtm_kernel(raster.face.reshape(-1), raster.bary.reshape(-1, 2), np.ascontiguousarray(mesh.faces, np.int64),
                 np.ascontiguousarray(mesh.positions, np.float64), np.ascontiguousarray(mesh.uvs, np.float64),
                 obj.to_model_point(camera.centre), directions, textures, weights, int(neighbours),
                 np.asarray(background, np.float32), colour, uv, needs_fallback)
    missing = np.flatnonzero(needs_fallback)
    if len(missing):
        flat = views.flat()[0] if fallback is None else fallback
        colour[missing] = sample_bilinear(np.ascontiguousarray(flat, np.float32), uv[missing])
    return Frame(colour.reshape(camera.height, camera.width, 3), raster.depth)
