"""The ``STRATA_dynamic_texture`` glTF extension (docs/model_file.md): writes and reads a dynamic texture's
planes and coefficient table on ``materials[0]``. The container (buffer views, images) is
:mod:`strata.exchange.gltf_container`; whole model files are :mod:`strata.exchange.model_file`.

Written: the mean texture as an sRGB 8-bit PNG (the material's ``baseColorTexture``, for plain viewers), and the
extension object: the texture's ``width`` × ``height``, ``parameter`` (``light`` or ``view``), per channel
(Y, U, V of linear BT.709 YUV) its size, box ``factor`` and ``planes`` (mean, then basis images) packed four to
an RGBA 8-bit PNG (a last partial image padded with 128), each plane p stored as q = round((p − bias)/scale) +
128 with its own ``scale`` and ``bias``; and the ``lut``: R × R × k little-endian float16 coefficients over the
octahedral map of the ``domain`` (sphere or hemisphere), in a buffer view.

Read back validated, before anything is decoded: every field's JSON type; sizes ≥ 1 and each channel's size
equal to ⌈texture size / factor⌉; ``planes`` ≥ 1 with exactly ⌈planes/4⌉ images and ``planes`` scales (finite,
in [0, :data:`MAX_SCALE`]) and biases (finite, |b| ≤ :data:`MAX_SCALE`), so every decoded plane value is finite
and bounded; all planes together at most :data:`MAX_TEXTURE_VALUES`; the LUT's resolution ≥ 2, its components
equal to the channels' basis count, its buffer view exactly R·R·k·2 bytes and its values finite; a LUT present
whenever there is a basis. Each image's PNG header must give the channel's size as 8-bit RGBA.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from strata.core.colour import linear_to_srgb8
from strata.exchange.gltf_container import GlbBuilder, GlbFile, image_size
from strata.model.direction_lut import DirectionLUT
from strata.model.dynamic_model import PARAMETERS, DynamicModel
from strata.model.dynamic_texture import ChannelBasis, DynamicTexture, QuantizedBasis, quantize_basis
from strata.model.octahedral import DOMAINS

EXTENSION = "STRATA_dynamic_texture"
CHANNELS = ("Y", "U", "V")
COLOR_SPACE = "linear BT.709 YUV"
FRAME = "the mesh's own; directions point from the surface toward the light or the viewer"
MAX_SCALE = 1e12  # |scale| and |bias| of a plane: keeps every plane value and every blend of them finite
MAX_TEXTURE_VALUES = 2**29  # planes × texels over all channels (2 GiB of float32)
MAX_FACTOR = 2**16
MAX_LUT_RESOLUTION = 2**15
RGBA = 6
SRGB_ROWS = 256


# ------------------------------------------------------------------------------------------------ writing


def packed_images(b: GlbBuilder, planes: Sequence[np.ndarray]) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Quantize ``planes`` (each h×w) to 8 bits and append them four to an RGBA PNG; the image indices and the
    quantization's scales and biases. Four planes are quantized at a time (each has its own scale and bias, so
    the codes are those of all at once): a 4096² basis's float temporaries would be gigabytes."""
    images, scales, biases = [], [], []
    for start in range(0, len(planes), 4):
        rgba = np.full((*np.shape(planes[start]), 4), 128, dtype=np.uint8)
        for j, plane in enumerate(planes[start:start + 4]):
            q = quantize_basis(np.asarray(plane, np.float32)[None])
            rgba[..., j] = (q.data[0].astype(np.int16) + 128).astype(np.uint8)
            scales.append(q.scale)
            biases.append(q.bias)
        images.append(b.image(rgba))
    return images, np.concatenate(scales), np.concatenate(biases)


def build_dynamic_texture(b: GlbBuilder, model: DynamicModel) -> tuple[int, dict]:
    """Append the mean texture and the planes and LUT of ``model`` to ``b``: the mean texture's image index and
    the STRATA_dynamic_texture extension object."""
    tex = model.texture
    h, w = tex.size
    mean = tex.reconstruct([np.zeros(len(ch.basis)) for ch in tex.channels])
    base = np.empty(mean.shape, np.uint8)
    for r in range(0, h, SRGB_ROWS):  # in bands: the float64 encoding of a 4096² texture at once is 1.5 GB
        base[r:r + SRGB_ROWS] = linear_to_srgb8(mean[r:r + SRGB_ROWS])
    del mean
    base = b.image(base)
    channels = []
    for name, ch in zip(CHANNELS, tex.channels, strict=True):
        planes = [ch.mean, *ch.basis]  # channel_planes' order, without stacking them
        images, scale, bias = packed_images(b, planes)
        channels.append({"name": name, "width": int(ch.mean.shape[1]), "height": int(ch.mean.shape[0]),
                         "factor": int(ch.factor), "planes": len(planes), "images": images,
                         "scale": scale.tolist(), "bias": bias.tolist()})
    extension = {"width": w, "height": h, "parameter": model.parameter, "colorSpace": COLOR_SPACE,
                 "channels": channels, "frame": FRAME}
    if model.fit is not None:
        extension["fit"] = model.fit
    if model.lut is not None:
        table = model.lut.table.astype("<f2")
        extension["lut"] = {"bufferView": b.view(table.tobytes()), "resolution": int(table.shape[0]),
                            "components": int(table.shape[2]), "componentType": "float16",
                            "domain": model.lut.domain}
    return base, extension


# ------------------------------------------------------------------------------------------------ reading


def read_dynamic_texture(glb: GlbFile) -> DynamicModel:
    """The stored dynamic-textured model of ``glb``: its mesh and STRATA_dynamic_texture, validated."""
    ext = glb.material_extension(EXTENSION, "the file holds no Strata dynamic texture")
    size = image_size(ext)
    parameter = ext.member("parameter").string(PARAMETERS, default="light")
    ext.member("colorSpace").string((COLOR_SPACE,), default=COLOR_SPACE)
    ext.member("frame").string(default=FRAME)
    specs, total = [], 0
    for c, ch in enumerate(ext.member("channels").items(length=len(CHANNELS))):
        ch.object()
        ch.member("name").string((CHANNELS[c],))
        factor = ch.member("factor").integer(1, MAX_FACTOR)
        shape = tuple(math.ceil(s / factor) for s in size)
        for key, want in (("height", shape[0]), ("width", shape[1])):
            ch.member(key).integer(want, want, note=f" (⌈{size[0 if key == 'height' else 1]}/{factor}⌉, the texture's "
                                               f"{key} at factor {factor})")
        planes = ch.member("planes").integer(1, MAX_TEXTURE_VALUES)
        total += planes * shape[0] * shape[1]
        if total > MAX_TEXTURE_VALUES:
            raise ch.member("planes").error(f"the planes so far hold {total} values, more than the "
                                            f"{MAX_TEXTURE_VALUES} a model may hold")
        images = ch.member("images").items(length=-(-planes // 4))
        scale = np.array([n.number(0, MAX_SCALE) for n in ch.member("scale").items(length=planes)], np.float32)
        bias = np.array([n.number(-MAX_SCALE, MAX_SCALE) for n in ch.member("bias").items(length=planes)], np.float32)
        specs.append((ch, factor, shape, planes, images, scale, bias))
    k = sum(planes - 1 for _, _, _, planes, _, _, _ in specs)
    lut = None
    if ext.has("lut"):
        lut = _read_lut(glb, ext.member("lut"), k)
    elif k:
        raise ext.member("lut").error(f"missing: the channels' {k} basis images need a coefficient table")
    channels = []
    for ch, factor, shape, planes, images, scale, bias in specs:
        codes = np.concatenate([np.moveaxis(glb.png(ref, shape, 8, RGBA, ch.path), -1, 0) for ref in images])[:planes]
        values = QuantizedBasis((codes.astype(np.int16) - 128).astype(np.int8), scale, bias).unpack()
        channels.append(ChannelBasis(values[0], values[1:], np.zeros((0, planes - 1), np.float32),
                                     np.zeros(planes - 1, np.float32), factor))
    fit = ext.member("fit").object() if ext.has("fit") else None  # informational: kept as written
    return DynamicModel(glb.mesh(), DynamicTexture(tuple(channels), size), lut, parameter, fit)


def _read_lut(glb: GlbFile, spec, k: int) -> DirectionLUT:
    spec.object()
    r = spec.member("resolution").integer(2, MAX_LUT_RESOLUTION)
    spec.member("components").integer(k, k, note=" (the channels' basis images)")
    spec.member("componentType").string(("float16",))
    domain = spec.member("domain").string(DOMAINS)
    view = glb.buffer_view(spec.member("bufferView"))
    need = r * r * k * 2
    if len(view.data) != need:
        raise spec.error(f"{view.path} holds {len(view.data)} bytes, a {r}×{r}×{k} float16 table needs {need}")
    table = np.frombuffer(view.data, dtype="<f2").astype(np.float32).reshape(r, r, k)
    if not np.isfinite(table).all():
        raise spec.error(f"the table in {view.path} holds non-finite values (NaN or infinity)")
    return DirectionLUT(table, domain)
