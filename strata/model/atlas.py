"""Texture atlas of a captured mesh: charts, LSCM parametrization and packing by xatlas (thesis §6.1.2).

xatlas cuts the mesh into charts, flattens each by least-squares conformal maps and packs them into a W×H
rectangle. It runs in a child process (``python -m strata.model.atlas``, arrays through its standard input
and output), because xatlas 0.0.11 is known to crash (segfault) on some meshes. A crash becomes an
:class:`InputError` there, not the end of the program. Vertices on chart seams are split,
so the atlased mesh has more vertices than the input but the same triangles.

**Resolution.** The texture should hold what the photos saw and no more. A photo sees a surface at depth z
with about f/z pixels per unit length, so ``texels_per_unit`` (the median of f/z over the views, at the
object's centre) gives the texture side √(A·t²/u) for surface area A and chart utilization u. That side is
capped by the requested maximum. xatlas is asked for one page of that side and picks the density itself.
Padding makes it overshoot, so the side asked for shrinks by the overshoot until the page fits. (Given a
density instead, xatlas spills the charts that do not fit onto further pages, whose UVs overlap the first.)
The atlas is refused, with the size it needs, when xatlas still
overshoots, or when the texture has fewer than (2·padding + 4)² texels per chart. Below that xatlas shrinks
charts to a few texels, and their padding overlaps.

**Stretch.** Per triangle, σ = (UV area in texels) / (3D area × t²) compares the texel density with the
chosen one. LSCM is conformal, not area-preserving, so σ varies between charts. The report gives its
area-weighted RMS of log₂ σ and the 5th–95th percentile range.
"""

from __future__ import annotations

import io
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh

PADDING = 2  # texels between charts, so bilinear sampling and gutter filling never mix two charts
MIN_SIDE = 16


@dataclass(frozen=True, eq=False)
class Atlas:
    """The atlased mesh (split seam vertices, UVs in [0, 1] with glTF's top-left origin), the texture size
    (H, W), and what the packing achieved."""

    mesh: TriangleMesh
    size: tuple[int, int]
    charts: int
    utilization: float
    texels_per_unit: float
    stretch_rms_log2: float
    stretch_range: tuple[float, float]

    def summary(self) -> str:
        lo, hi = self.stretch_range
        return (f"{self.charts} charts in {self.size[1]}×{self.size[0]} texels, {100 * self.utilization:.0f} % used, "
                f"{self.texels_per_unit:.0f} texels/unit, stretch σ 5–95 %: {lo:.2f}–{hi:.2f}")


def _xatlas_child() -> None:
    """The child's side: read the mesh and options as .npz from stdin, write the atlas as .npz to stdout."""
    import xatlas

    job = np.load(io.BytesIO(sys.stdin.buffer.read()))
    atlas = xatlas.Atlas()
    atlas.add_mesh(job["vertices"], job["faces"])
    pack = xatlas.PackOptions()
    pack.padding, pack.bilinear = PADDING, True
    pack.resolution, pack.texels_per_unit = int(job["side"]), float(job["texels_per_unit"])
    atlas.generate(xatlas.ChartOptions(), pack)
    mapping, indices, uvs = atlas.get_mesh(0)
    out = io.BytesIO()
    np.savez(out, mapping=mapping, indices=indices, uvs=uvs,
             stats=np.array([atlas.chart_count, atlas.width, atlas.height, atlas.utilization, atlas.atlas_count]))
    sys.stdout.buffer.write(out.getvalue())


def build_atlas(mesh: TriangleMesh, max_side: int, texels_per_unit: float | None = None) -> Atlas:
    """Atlas ``mesh`` into at most ``max_side``² texels, at ``texels_per_unit`` when given (photo footprint)."""
    faces = mesh.faces.astype(np.uint32)
    p = mesh.positions.astype(np.float64)
    face_area = 0.5 * np.linalg.norm(np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]),
                                     axis=1)
    area = float(face_area.sum())
    if not area > 0:
        raise InputError("mesh", "faces", "the mesh has no area to put a texture on")
    side = max_side
    if texels_per_unit is not None:
        side = int(min(max_side, max(MIN_SIDE, math.ceil(math.sqrt(area / 0.7) * texels_per_unit))))
    # xatlas, given a side and no density, picks the density that packs every chart onto one page of about that
    # side; padding makes it overshoot, so the side asked for shrinks until the page fits
    # side, shrinking by the overshoot; padding makes the page's size affine rather than proportional in the side
    # asked for (lego's 9 000 charts: 1024 → 1787, 500 → 1191), so from the second try on the side is aimed
    # through the last two tries (a secant) at 0.98 of the maximum
    tries: list[tuple[int, int]] = []
    for _ in range(8):
        result = _run_guarded(mesh.positions.astype(np.float32), faces, side, 0.0)
        mapping, indices, uvs, charts, width, height, utilization, pages = result
        if max(width, height) <= max_side and pages == 1:
            break
        tries.append((side, max(width, height)))
        side = int(side * min(max_side / max(width, height), 1.0) * 0.98)
        if len(tries) >= 2 and pages == 1 and tries[-1][0] != tries[-2][0]:
            (s0, g0), (s1, g1) = tries[-2], tries[-1]
            slope = (g1 - g0) / (s1 - s0)
            if slope > 0:
                side = min(side, int(s1 + (0.98 * max_side - g1) / slope))
        if side < MIN_SIDE:
            break
    if max(width, height) > max_side or pages != 1:
        raise InputError("--texture", "texture", f"the atlas of {charts} charts needs {width}×{height} texels with "
                         f"{PADDING}-texel padding; {max_side}² does not fit it (raise --texture or lower --faces)")
    least = math.ceil(math.sqrt(charts) * (2 * PADDING + 4))
    if least > max_side:
        raise InputError("--texture", "texture", f"the atlas has {charts} charts: with {PADDING}-texel padding it "
                         f"needs at least {least}×{least} texels, more than {max_side}² (raise --texture or lower "
                         "--faces)")
    uv = uvs.astype(np.float64)
    new_faces = indices.reshape(-1, 3).astype(np.int32)
    d1, d2 = uv[new_faces[:, 1]] - uv[new_faces[:, 0]], uv[new_faces[:, 2]] - uv[new_faces[:, 0]]
    texel_area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) * width * height
    density = math.sqrt(texel_area.sum() / area)
    sigma = texel_area / np.maximum(face_area * density**2, 1e-30)
    good = face_area > 0
    log_sigma = np.log2(np.maximum(sigma[good], 1e-12))
    rms = float(np.sqrt(np.average(log_sigma**2, weights=face_area[good])))
    normals = mesh.normals[mapping] if mesh.normals is not None else None
    atlased = TriangleMesh(mesh.positions[mapping], new_faces, uvs.astype(np.float32), normals).validated("atlas")
    return Atlas(atlased, (int(height), int(width)), int(charts), float(utilization), density, rms,
                 (float(np.percentile(sigma[good], 5)), float(np.percentile(sigma[good], 95))))


def _run_guarded(vertices: np.ndarray, faces: np.ndarray, side: int, tpu: float) -> tuple:
    job = io.BytesIO()
    np.savez(job, vertices=vertices, faces=faces, side=side, texels_per_unit=tpu)
    child = subprocess.run([sys.executable, "-m", "strata.model.atlas"], input=job.getvalue(), capture_output=True)
    if child.returncode != 0:
        why = f"signal {-child.returncode}" if child.returncode < 0 else child.stderr.decode(errors="replace")[-300:]
        raise InputError("mesh", "atlas", f"xatlas failed on this mesh ({len(faces)} triangles: {why.strip()}); "
                         "decimate it further (--faces) and try again")
    result = np.load(io.BytesIO(child.stdout))
    charts, width, height, utilization, pages = result["stats"]
    return result["mapping"], result["indices"], result["uvs"], int(charts), int(width), int(height), \
        float(utilization), int(pages)


if __name__ == "__main__":
    _xatlas_child()
