"""The dynamic texture as a Blender shader node graph (thesis §4.5.3; the maths of ``strata/apps/web/dynamic.glsl``).

Per shading point:

1. **Direction** d in the mesh's own frame (the frame of the file's POSITIONs). ``view``: Geometry → Incoming
   (world, from the point toward the viewer); ``light``: the world direction toward the light, a Combine XYZ
   whose inputs are driven by a light object's local +Z axis. Vector Transform world → object, then from
   Blender's object frame back to glTF's: the importer turns glTF's +Y up into Blender's +Z up,
   (x, y, z)_Blender = (x, −z, y)_glTF, so d = (x_b, z_b, −y_b).
2. **Octahedral map** (``strata/model/octahedral.py``), to (u, v) ∈ [−1, 1]². Sphere: p = d / (|x| + |y| + |z|),
   (u, v) = (p_x, p_y) where p_z ≥ 0, else ((1 − |p_y|) sgn p_x, (1 − |p_x|) sgn p_y), sgn 0 = +1.
   Hemisphere: z ← max(z, 0), p = d / (|x| + |y| + z), (u, v) = (p_x + p_y, p_x − p_y).
3. **Coefficients**: the R×R table sampled bilinearly at texel position x = (u + 1)·R/2 − ½ (texel centres at
   (i + ½)/R). Hemisphere: x clamped to [0, R − 1] (its border is the horizon). Sphere: the table is stored padded
   by one texel across the map's fold ((R + 2)², ``glb.padded_sphere_table``) and sampled at x + 1, so the edge
   wrap is exact. Four coefficients per RGBA float image.
4. **Planes**: per channel of w×h texels at texture coordinate (s, t) (glTF's, top-left origin; Blender's UV
   has v flipped, t = 1 − v), x = clamp(s·σ_u·w − ½, 0, w − 1) with σ = W/(f·w) the channel's scale, bilinear with
   clamp to edge, as ``strata/render/sampling.py``. A plane value is p = scale·(255·c − 128) + bias from the
   Non-Color byte c ∈ [0, 1]; four planes per RGBA image, as the file stores them.
5. **Blend** in linear YUV: t_c = plane₀ + Σ_k y_k plane_k, then R = Y + 1.5748 V, B = Y + 1.8556 U,
   G = (Y − 0.2126 R − 0.0722 B)/0.7152, into an Emission shader of strength 1 (the texture already holds the
   light).

6. **Displacement** (``STRATA_displacement``, docs/model_file.md): S = P + d N, d = (2q − 1)·scale from the
   16-bit height image bilinear at the UV, N the vertex normals blended linearly and not renormalized (a mesh
   attribute), into a Vector Displacement node (object space, midlevel 0) on the Material Output's Displacement.
   Without a dynamic texture the Emission is ``strata render``'s grey ρ (a + (1 − a) max(n·l, 0)) of the normal
   image n at the UV and the driven light l.

Bilinear filtering is done here from four *Closest* look-ups at texel centres, not by the image node's *Linear*
mode: EEVEE's Linear uses mipmaps and anisotropic filtering, which blur a table sampled at a fast-changing
coordinate, and the GPU's filtering weights have few bits; four exact texel reads make Cycles and EEVEE compute
the reference's own sums.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import bpy
import numpy as np

from .glb import Displacement, DynamicTexture, padded_sphere_table

NORMAL_ATTRIBUTE = "strata_normal"  # the vertex normals N of S = P + d N, per vertex, unnormalized blend
ALBEDO, AMBIENT = 0.8, 0.15  # strata.render.frame_renderer's grey of a displacement map alone


class Graph:
    """A thin builder over a node tree: each call adds a node, links its inputs and returns its output."""

    def __init__(self, tree: bpy.types.NodeTree):
        self.tree = tree
        self.count = 0

    def node(self, kind: str, **props) -> bpy.types.Node:
        node = self.tree.nodes.new(kind)
        for key, value in props.items():
            setattr(node, key, value)
        # a rough layout by creation order, so the graph is readable when opened
        node.location = (200 * (self.count // 40), -60 * (self.count % 40))
        self.count += 1
        return node

    def link(self, socket: bpy.types.NodeSocket, value) -> None:
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        else:
            socket.default_value = value

    def math(self, operation: str, a, b=0.0, c=0.0) -> bpy.types.NodeSocket:
        node = self.node("ShaderNodeMath", operation=operation, use_clamp=False)
        for socket, value in zip(node.inputs, (a, b, c), strict=False):
            self.link(socket, value)
        return node.outputs[0]

    def add(self, a, b):
        return self.math("ADD", a, b)

    def sub(self, a, b):
        return self.math("SUBTRACT", a, b)

    def mul(self, a, b):
        return self.math("MULTIPLY", a, b)

    def madd(self, a, b, c):
        """a·b + c."""
        return self.math("MULTIPLY_ADD", a, b, c)

    def lerp(self, a, b, f):
        """a + f·(b − a), i.e. (1 − f)·a + f·b."""
        return self.madd(f, self.sub(b, a), a)

    def sign(self, a):
        """sgn a with sgn 0 = +1: 1 − 2·[a < 0]."""
        return self.madd(self.math("LESS_THAN", a, 0.0), -2.0, 1.0)

    def separate(self, vector) -> tuple:
        node = self.node("ShaderNodeSeparateXYZ")
        self.link(node.inputs[0], vector)
        return tuple(node.outputs)

    def combine(self, x, y, z) -> bpy.types.NodeSocket:
        node = self.node("ShaderNodeCombineXYZ")
        for socket, value in zip(node.inputs, (x, y, z), strict=True):
            self.link(socket, value)
        return node.outputs[0]

    def vector_lerp(self, a, b, f):
        node = self.node("ShaderNodeMix", data_type="VECTOR", clamp_factor=False)
        self.link(node.inputs["Factor"], f)
        self.link(node.inputs[4], a)  # the vector A and B sockets (the float and colour ones are hidden)
        self.link(node.inputs[5], b)
        return node.outputs[1]


@dataclass(frozen=True)
class Texels:
    """The four texel-centre coordinates around a sample and its bilinear weights (fx, fy)."""
    corners: tuple  # (i0, j0), (i1, j0), (i0, j1), (i1, j1): Blender image coordinates, vector sockets
    fx: object
    fy: object


def clamped_axis(g: Graph, x, size: int) -> tuple:
    """Texel indices i0, i1 and weight f at texel position x, clamped to the edge (sampling.texel_position):
    x ← clamp(x, 0, n − 1), i0 = min(⌊x⌋, max(n − 2, 0)), i1 = min(i0 + 1, n − 1), f = x − i0."""
    x = g.math("MINIMUM", g.math("MAXIMUM", x, 0.0), size - 1.0)
    i0 = g.math("MINIMUM", g.math("FLOOR", x), float(max(size - 2, 0)))
    i1 = g.math("MINIMUM", g.add(i0, 1.0), size - 1.0)
    return i0, i1, g.sub(x, i0)


def texels(g: Graph, xi: tuple, yi: tuple, width: int, height: int, flip_rows: bool) -> Texels:
    """Blender image coordinates of texel centres ((i + ½)/w, (j + ½)/h); with ``flip_rows`` the row j counts
    from the top (glTF) and becomes Blender's h − 1 − j (its images start at the bottom row)."""
    def row(j):
        return g.math("DIVIDE", g.sub(height - 0.5, j) if flip_rows else g.add(j, 0.5), float(height))

    def col(i):
        return g.math("DIVIDE", g.add(i, 0.5), float(width))

    (i0, i1, fx), (j0, j1, fy) = xi, yi
    c0, c1, r0, r1 = col(i0), col(i1), row(j0), row(j1)
    return Texels(tuple(g.combine(c, r, 0.0) for c, r in ((c0, r0), (c1, r0), (c0, r1), (c1, r1))), fx, fy)


def bilinear(g: Graph, image: bpy.types.Image, at: Texels) -> tuple:
    """The four channels of ``image`` blended bilinearly from four Closest reads at ``at``'s texel centres."""
    colours, alphas = [], []
    for corner in at.corners:
        node = g.node("ShaderNodeTexImage", image=image, interpolation="Closest", extension="EXTEND")
        g.link(node.inputs["Vector"], corner)
        colours.append(node.outputs["Color"])
        alphas.append(node.outputs["Alpha"])
    rgb = g.vector_lerp(g.vector_lerp(colours[0], colours[1], at.fx), g.vector_lerp(colours[2], colours[3], at.fx),
                        at.fy)
    alpha = g.lerp(g.lerp(alphas[0], alphas[1], at.fx), g.lerp(alphas[2], alphas[3], at.fx), at.fy)
    return (*g.separate(rgb), alpha)


def octahedral(g: Graph, d, domain: str) -> tuple:
    """(u, v) ∈ [−1, 1]² of direction d (any length > 0) on the ``domain``'s octahedral map."""
    x, y, z = g.separate(d)
    if domain == "hemisphere":
        z = g.math("MAXIMUM", z, 0.0)
    s = g.add(g.add(g.math("ABSOLUTE", x), g.math("ABSOLUTE", y)), g.math("ABSOLUTE", z))
    px, py = g.math("DIVIDE", x, s), g.math("DIVIDE", y, s)
    if domain == "hemisphere":
        return g.add(px, py), g.sub(px, py)
    lower = g.math("LESS_THAN", g.math("DIVIDE", z, s), 0.0)  # the lower half folds over the diamond's edges
    ul = g.mul(g.sub(1.0, g.math("ABSOLUTE", py)), g.sign(px))
    vl = g.mul(g.sub(1.0, g.math("ABSOLUTE", px)), g.sign(py))
    return g.lerp(px, ul, lower), g.lerp(py, vl, lower)


def float_image(name: str, rgba: np.ndarray) -> bpy.types.Image:
    """A float RGBA image from rows (h, w, 4), row 0 at the bottom (Blender's order), data (no colour
    management), alpha kept as a fourth channel, packed into the .blend as OpenEXR so it survives a save."""
    h, w, _ = rgba.shape
    image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True, is_data=True)
    image.alpha_mode = "CHANNEL_PACKED"
    image.pixels.foreach_set(np.ascontiguousarray(rgba, np.float32).ravel())
    image.file_format = "OPEN_EXR"
    image.pack()
    return image


def lut_images(name: str, table: np.ndarray, domain: str) -> list:
    """The coefficient table (R, R, k) as ⌈k/4⌉ RGBA float images: texel (i, j) at column i, row j."""
    if domain == "sphere":
        table = padded_sphere_table(table)
    r, _, k = table.shape
    padded = np.zeros((r, r, 4 * -(-k // 4)), np.float32)
    padded[..., :k] = table
    # image rows are j (along v) and columns i (along u): the table transposed
    return [float_image(f"{name} coefficients {n}", padded[:, :, 4 * n:4 * n + 4].transpose(1, 0, 2))
            for n in range(padded.shape[2] // 4)]


def coefficients(g: Graph, d, texture: DynamicTexture, images: Sequence) -> list:
    """The k coefficient sockets at direction d: bilinear in the table (see the module docstring, step 3)."""
    u, v = octahedral(g, d, texture.domain)
    r = texture.lut.shape[0]
    xu = g.madd(u, 0.5 * r, 0.5 * r - 0.5)  # (u + 1)·R/2 − ½
    xv = g.madd(v, 0.5 * r, 0.5 * r - 0.5)
    if texture.domain == "hemisphere":
        at = texels(g, clamped_axis(g, xu, r), clamped_axis(g, xv, r), r, r, False)
    else:
        def axis(x):  # in the padded table: x + 1 ∈ [½, R + ½], so ⌊x + 1⌋ + 1 ≤ R + 1 needs no clamp
            x = g.add(x, 1.0)
            i0 = g.math("FLOOR", x)
            return i0, g.add(i0, 1.0), g.sub(x, i0)
        at = texels(g, axis(xu), axis(xv), r + 2, r + 2, False)
    values = [c for image in images for c in bilinear(g, image, at)]
    return values[:texture.lut.shape[2]]


def uv_texels(g: Graph, uv, width: int, height: int, su: float = 1.0, sv: float = 1.0) -> Texels:
    """The texels of a width × height image around the mesh's UV (s, t) (Blender's; glTF's v = 1 − t): texel
    position x = clamp(s·σ_u·w − ½, 0, w − 1), likewise along v, clamped to the edge (sampling.texel_position);
    σ is a dynamic-texture channel's scale W/(f·w), 1 for the displacement's full-size images."""
    s, t, _ = g.separate(uv)
    xs = g.madd(s, su * width, -0.5)
    xt = g.madd(g.sub(1.0, t), sv * height, -0.5)
    return texels(g, clamped_axis(g, xs, width), clamped_axis(g, xt, height), width, height, True)


def channel_value(g: Graph, texture: DynamicTexture, index: int, images: Sequence, weights: Sequence, uv) -> object:
    """t_c = Σ_p w_p · (scale_p·(255·c_p − 128) + bias_p) at the mesh's UV (step 4), w_0 = 1."""
    channel = texture.channels[index]
    at = uv_texels(g, uv, channel.width, channel.height, texture.width / (channel.factor * channel.width),
                   texture.height / (channel.factor * channel.height))
    total = None
    for n, image in enumerate(images):
        for plane, c in enumerate(bilinear(g, image, at), start=4 * n):
            if plane >= channel.planes:
                break
            scale, bias = channel.scale[plane], channel.bias[plane]
            p = g.madd(c, 255.0 * scale, bias - 128.0 * scale)
            term = p if plane == 0 else g.mul(p, weights[plane - 1])
            total = term if total is None else g.add(total, term)
    return total


def mesh_direction(g: Graph, world) -> object:
    """A world direction in the mesh's glTF frame: Vector Transform world → object, then (x_b, z_b, −y_b)."""
    node = g.node("ShaderNodeVectorTransform", vector_type="VECTOR", convert_from="WORLD", convert_to="OBJECT")
    g.link(node.inputs[0], world)
    x, y, z = g.separate(node.outputs[0])
    return g.combine(x, z, g.mul(y, -1.0))


def light_input(g: Graph, light: bpy.types.Object | None) -> object:
    """A Combine XYZ driven by ``light``'s local +Z axis in the world (the column 2 of its matrix_world), the
    direction toward a sun lamp; a fixed (0, 0, 1) without a light."""
    node = g.node("ShaderNodeCombineXYZ", label="toward the light (driven)")
    node.inputs[2].default_value = 1.0
    if light is not None:
        for row, socket in enumerate(node.inputs):
            driver = socket.driver_add("default_value").driver
            driver.type = "SUM"
            var = driver.variables.new()
            var.type = "SINGLE_PROP"
            var.targets[0].id_type = "OBJECT"
            var.targets[0].id = light
            var.targets[0].data_path = f"matrix_world[2][{row}]"  # RNA stores matrices column-major
    return node.outputs[0]


def texture_colour(g: Graph, texture: DynamicTexture, plane_images: Sequence[Sequence], light, uv,
                   name: str) -> object:
    """The dynamic texture's linear RGB at the mesh's UV (module docstring, steps 1–5)."""
    k = 0 if texture.lut is None else texture.lut.shape[2]
    weights: list = []
    if k:
        world = g.node("ShaderNodeNewGeometry").outputs["Incoming"] if texture.parameter == "view" else light
        weights = coefficients(g, mesh_direction(g, world), texture, lut_images(name, texture.lut, texture.domain))
    values, first = [], 0
    for index, channel in enumerate(texture.channels):
        basis = channel.planes - 1
        values.append(channel_value(g, texture, index, plane_images[index], weights[first:first + basis], uv))
        first += basis
    y, u, v = values
    r = g.madd(v, 1.5748, y)
    b = g.madd(u, 1.8556, y)
    green = g.math("DIVIDE", g.sub(g.sub(y, g.mul(r, 0.2126)), g.mul(b, 0.0722)), 0.7152)
    return g.combine(r, green, b)


def vector_math(g: Graph, operation: str, a, b=None, output: int = 0) -> bpy.types.NodeSocket:
    node = g.node("ShaderNodeVectorMath", operation=operation)
    g.link(node.inputs[0], a)
    if b is not None:
        g.link(node.inputs[1], b)
    return node.outputs[output]


def displacement_lambert(g: Graph, displacement: Displacement, normal_image: bpy.types.Image, light, uv) -> object:
    """``strata render``'s grey of a displacement map without a dynamic texture (strata.render.frame_renderer):
    c = ρ (a + (1 − a) max(n·l, 0)), ρ = 0.8, a = 0.15, n the normal image (n = 2c/255 − 1, glTF mesh frame)
    bilinear at the UV, turned into Blender's object frame (x, −z, y), then to the world as a normal and
    normalized; l the world direction toward the light (the driven ``light`` socket)."""
    at = uv_texels(g, uv, displacement.width, displacement.height)
    x, y, z, _ = (g.madd(c, 2.0, -1.0) for c in bilinear(g, normal_image, at))
    node = g.node("ShaderNodeVectorTransform", vector_type="NORMAL", convert_from="OBJECT", convert_to="WORLD")
    g.link(node.inputs[0], g.combine(x, g.mul(z, -1.0), y))
    cos = vector_math(g, "DOT_PRODUCT", vector_math(g, "NORMALIZE", node.outputs[0]), light, output=1)
    grey = g.madd(g.math("MAXIMUM", cos, 0.0), ALBEDO * (1.0 - AMBIENT), ALBEDO * AMBIENT)
    return g.combine(grey, grey, grey)


def displacement_vector(g: Graph, displacement: Displacement, height_image: bpy.types.Image, uv) -> object:
    """The object-space displacement d·N of S = P + d N (docs/model_file.md): d = (2q − 1)·scale from the
    height image's grey q ∈ [0, 1] (16-bit), bilinear at the UV; N the vertex normals interpolated linearly and
    not renormalized (the mesh attribute :data:`NORMAL_ATTRIBUTE`, written by the importer)."""
    at = uv_texels(g, uv, displacement.width, displacement.height)
    d = g.madd(bilinear(g, height_image, at)[0], 2.0 * displacement.scale, -displacement.scale)
    normal = g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name=NORMAL_ATTRIBUTE)
    node = g.node("ShaderNodeVectorDisplacement", space="OBJECT")
    scaled = g.node("ShaderNodeVectorMath", operation="SCALE")
    g.link(scaled.inputs[0], normal.outputs["Vector"])
    g.link(scaled.inputs["Scale"], d)
    g.link(node.inputs["Vector"], scaled.outputs[0])
    node.inputs["Midlevel"].default_value = 0.0
    node.inputs["Scale"].default_value = 1.0
    return node.outputs[0]


def build_material(material: bpy.types.Material, texture: DynamicTexture | None, plane_images: Sequence[Sequence],
                   light: bpy.types.Object | None = None, displacement: Displacement | None = None,
                   displacement_images: Sequence = ()) -> None:
    """Replace ``material``'s nodes by an Emission shader of the dynamic texture's graph (module docstring), or,
    for a displacement map alone, of :func:`displacement_lambert`; a displacement map also drives the Material
    Output's Displacement (:func:`displacement_vector`, true displacement: the object needs subdivision).

    ``plane_images[c]`` are channel c's RGBA byte images (Non-Color, channel-packed), four planes each;
    ``displacement_images`` the height and the normal image (Non-Color).
    """
    tree = material.node_tree
    tree.nodes.clear()
    g = Graph(tree)
    uv = g.node("ShaderNodeUVMap").outputs[0]
    light_socket = light_input(g, light) if texture is None or texture.parameter == "light" else None
    if texture is not None:
        colour = texture_colour(g, texture, plane_images, light_socket, uv, material.name)
    else:
        colour = displacement_lambert(g, displacement, displacement_images[1], light_socket, uv)
    emission = g.node("ShaderNodeEmission")
    g.link(emission.inputs["Color"], colour)
    emission.inputs["Strength"].default_value = 1.0
    output = g.node("ShaderNodeOutputMaterial")
    g.link(output.inputs["Surface"], emission.outputs[0])
    if displacement is not None:
        g.link(output.inputs["Displacement"], displacement_vector(g, displacement, displacement_images[0], uv))
        material.displacement_method = "DISPLACEMENT"  # true displacement, not bump
        material.max_vertex_displacement = displacement.scale  # EEVEE's bound for culling the moved vertices
