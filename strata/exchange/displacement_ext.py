"""The ``STRATA_displacement`` glTF extension (docs/model_file.md, thesis §5): writes and reads a displacement
map over a base mesh on ``materials[0]``. The container (buffer views, images, the mesh) is
:mod:`strata.exchange.gltf_container`; whole model files are :mod:`strata.exchange.model_file`.

Written: the height as a 16-bit grey PNG, q = round((d/scale + 1)/2 · 65535), and its ``scale`` (max |d|);
the model-frame unit normals of the high surface as an 8-bit RGB PNG (n = 2c/255 − 1); the same normals in
tangent space as a third PNG, for the material's ``normalTexture`` (plain viewers bump-map the base mesh);
``faceRange``, per triangle the (min, max) of d as little-endian float32 in a buffer view; ``hitFraction``.
The base mesh itself (with ``NORMAL``, the displacement directions, and ``TANGENT``) is the primitive's.

Read back validated: every field's JSON type; the map's size (≥ 1, at most
:data:`~strata.exchange.gltf_container.MAX_PIXELS`) and each PNG's header (that size, 16-bit grey and 8-bit
RGB) before decoding; ``scale`` finite in [0, :data:`MAX_SCALE`]; ``faceRange`` one float32 pair per base
triangle, finite, within ±:data:`MAX_SCALE`; ``hitFraction`` in [0, 1]; a base mesh with normals.
"""

from __future__ import annotations

import numpy as np

from strata.exchange.gltf_container import GlbBuilder, GlbFile, image_size
from strata.model.displacement_bake import DisplacementMap, tangent_space_normals

DISPLACEMENT = "STRATA_displacement"
ENCODING = "d = (2 q / 65535 - 1) * scale, q the 16-bit grey value; S = P + d N"
DIRECTION = "N = the barycentric blend of the vertex NORMALs, not renormalized"
NORMAL_ENCODING = "n = 2 c / 255 - 1 per RGB channel, unit normals in the mesh's frame"
FACE_RANGE_LAYOUT = "(min d, max d) per triangle"
MAX_SCALE = 1e12  # |d| in model units: keeps the displaced surface and the volumes around it finite
GREY, RGB = 0, 2


# ------------------------------------------------------------------------------------------------ writing


def build_displacement(b: GlbBuilder, dmap: DisplacementMap) -> tuple[dict, int]:
    """Append the height, model-frame and tangent-space normal images and the face ranges of ``dmap`` to ``b``:
    the STRATA_displacement extension object and the tangent-space normal map's image index."""
    scale = dmap.scale
    q = np.rint((dmap.height.astype(np.float64) / max(scale, 1e-30) + 1.0) / 2.0 * 65535.0)
    q = q.clip(0, 65535).astype(np.uint16)
    height_image = b.image(q)
    model_normals = b.image(np.rint((dmap.normals + 1.0) / 2.0 * 255.0).clip(0, 255).astype(np.uint8))
    tangent_normals = b.image(np.rint((tangent_space_normals(dmap) + 1.0) / 2.0 * 255.0).clip(0, 255)
                              .astype(np.uint8))
    h, w = dmap.size
    extension = {
        "width": w, "height": h, "scale": scale, "image": height_image,
        "encoding": ENCODING, "direction": DIRECTION,
        "normalImage": model_normals, "normalEncoding": NORMAL_ENCODING,
        "faceRange": {"bufferView": b.view(dmap.face_range.astype("<f4").tobytes()), "count": len(dmap.face_range),
                      "componentType": "float32", "layout": FACE_RANGE_LAYOUT},
        "hitFraction": dmap.hit_fraction,
    }
    return extension, tangent_normals


# ------------------------------------------------------------------------------------------------ reading


def read_displacement(glb: GlbFile) -> DisplacementMap:
    """The displacement map of ``glb``: its base mesh and STRATA_displacement, validated."""
    ext = glb.material_extension(DISPLACEMENT, "the file holds no Strata displacement map")
    mesh = glb.mesh()
    if mesh.normals is None:
        raise glb.error("meshes[0].primitives[0].attributes.NORMAL",
                        "the base mesh has no normals (the displacement directions)")
    size = image_size(ext)
    scale = ext.member("scale").number(0, MAX_SCALE)
    for key in ("encoding", "direction", "normalEncoding"):
        ext.member(key).string(default="")
    q = glb.png(ext.member("image"), size, 16, GREY, f"{ext.path} (the height map)")
    normals = glb.png(ext.member("normalImage"), size, 8, RGB, f"{ext.path} (the normal map)")
    height = ((2.0 * q.astype(np.float64) / 65535.0 - 1.0) * scale).astype(np.float32)
    spec = ext.member("faceRange")
    spec.object()
    faces = len(mesh.faces)
    spec.member("count").integer(faces, faces, note=" (the base mesh's triangles)")
    spec.member("componentType").string(("float32",))
    spec.member("layout").string(default=FACE_RANGE_LAYOUT)
    view = glb.buffer_view(spec.member("bufferView"))
    if len(view.data) != 8 * faces:
        raise spec.error(f"{view.path} holds {len(view.data)} bytes, {faces} (min, max) float32 pairs need "
                         f"{8 * faces}")
    face_range = np.frombuffer(view.data, dtype="<f4").astype(np.float32)
    if not (np.isfinite(face_range).all() and np.abs(face_range).max() <= MAX_SCALE):
        raise spec.error(f"the ranges in {view.path} hold non-finite values or values beyond ±{MAX_SCALE:g}")
    hit_fraction = ext.member("hitFraction").number(0, 1, default=1.0)
    n = normals.astype(np.float32) * (2.0 / 255.0) - 1.0
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return DisplacementMap(mesh, height, n.astype(np.float32), face_range.reshape(-1, 2), hit_fraction)
