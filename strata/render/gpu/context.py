"""GL context creation, capability limits and shader loading for the GPU renderer (thesis §4.5).

The renderer needs OpenGL 4.3 core: float colour attachments with blending (accumulation without clamping,
§4.5.1), texture arrays and vertex-shader texture fetches (§4.5.3), and shader storage buffers (per-vertex
coefficients of the packed technique). What a technique needs beyond that — texture size, texture units,
array layers, vertex outputs — depends on the model, so each technique checks it against :class:`Limits`
and raises :class:`UnsupportedTechnique` naming the GL limit, the value needed and the context's value.

Shaders live beside this module as ``*.vert``, ``*.frag`` and ``*.glsl`` files. A line ``#include "x.glsl"``
is replaced by that file, and ``#define`` lines for the model's counts are inserted after ``#version``.

GPU resources are cached per object identity (:class:`ResourceCache`): textures and buffers are keyed by the
Python object they were made from (a mesh, a dynamic model, a material), held weakly, so re-rendering the
same scene uploads nothing, and when the object is garbage collected its GL objects are released at the
next frame (GL calls must come from the context's thread).
"""

from __future__ import annotations

import re
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import moderngl
import numpy as np

from strata.core.errors import InputError

GL_REQUIRED = 430
SHADER_DIR = Path(__file__).resolve().parent


class UnsupportedTechnique(InputError):
    """The context lacks a feature or limit a technique needs for this scene: ``field`` is the GL name."""


@dataclass(frozen=True)
class Limits:
    """The GL limits the techniques check (names as in the GL specification)."""

    max_texture_size: int
    max_texture_image_units: int
    max_vertex_texture_image_units: int
    max_vertex_output_components: int
    max_fragment_input_components: int
    max_array_texture_layers: int

    @classmethod
    def of(cls, ctx: moderngl.Context, max_texture_units: int | None = None) -> Limits:
        """The context's limits; ``max_texture_units`` caps the texture units (to test multi-pass paths)."""
        info = ctx.info
        units = int(info["GL_MAX_TEXTURE_IMAGE_UNITS"])
        return cls(int(info["GL_MAX_TEXTURE_SIZE"]), units if max_texture_units is None else
                   min(units, max_texture_units), int(info["GL_MAX_VERTEX_TEXTURE_IMAGE_UNITS"]),
                   int(info["GL_MAX_VERTEX_OUTPUT_COMPONENTS"]), int(info["GL_MAX_FRAGMENT_INPUT_COMPONENTS"]),
                   int(info["GL_MAX_ARRAY_TEXTURE_LAYERS"]))


def require(technique: str, limit: str, needed: int, have: int, what: str) -> None:
    """Raise :class:`UnsupportedTechnique` when ``needed`` exceeds the context's ``have`` of GL ``limit``."""
    if needed > have:
        raise UnsupportedTechnique(technique, limit, f"{what} needs {limit} ≥ {needed}, the context has {have}")


def require_texture(technique: str, limits: Limits, shape: tuple[int, ...], what: str) -> None:
    """A 2D texture of ``shape`` (h, w, ...) must fit GL_MAX_TEXTURE_SIZE."""
    require(technique, "GL_MAX_TEXTURE_SIZE", max(shape[:2]), limits.max_texture_size, what)


def create_context() -> moderngl.Context:
    """A standalone (headless EGL) OpenGL 4.3+ core context."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=GL_REQUIRED)
    except Exception as exc:  # moderngl raises plain Exceptions for missing drivers or versions
        raise UnsupportedTechnique("GPU renderer", "OpenGL context", f"could not create an EGL OpenGL "
                                   f"{GL_REQUIRED // 100}.{GL_REQUIRED // 10 % 10} core context: {exc}") from None


@cache
def _read(name: str) -> str:
    text = (SHADER_DIR / name).read_text(encoding="utf-8")
    return re.sub(r'^#include "([\w.]+)"$', lambda m: _read(m.group(1)), text, flags=re.MULTILINE)


def shader_source(name: str, defines: dict[str, int | float] | None = None) -> str:
    """The shader file ``name`` with its includes resolved and ``defines`` inserted after ``#version``."""
    head, _, body = _read(name).partition("\n")
    lines = [f"#define {k} {v}" for k, v in (defines or {}).items()]
    return "\n".join([head, *lines, body])


# ---------------------------------------------------------------------------------------------------------
# Cached resources and uniforms.



def _release(value: Any) -> None:
    if isinstance(value, list | tuple):
        for v in value:
            _release(v)
    elif isinstance(value, dict):
        for v in value.values():
            _release(v)
        value.clear()  # a later finalizer of the same owner then finds nothing to release twice
    elif hasattr(value, "release") and hasattr(value, "mglo"):
        value.release()
    elif hasattr(value, "__dict__"):
        for v in vars(value).values():
            _release(v)


class ResourceCache:
    """GL objects per (owner, key); ``created`` counts every texture, buffer and vertex array made."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.created = 0
        self._entries: weakref.WeakKeyDictionary[object, dict] = weakref.WeakKeyDictionary()
        self._stale: list[dict] = []

    def get(self, owner: object, key: object, make: Callable[[], Any]) -> Any:
        per = self._entries.get(owner)
        if per is None:
            per = self._entries[owner] = {}
            weakref.finalize(owner, self._stale.append, per)
        if key not in per:
            per[key] = make()
        return per[key]

    def collect(self) -> None:
        """Release the resources of owners that no longer exist."""
        while self._stale:
            _release(self._stale.pop())

    def release(self) -> None:
        self.collect()
        for per in list(self._entries.values()):
            _release(per)
        self._entries.clear()

    # Every GL object the techniques cache is made through these, so ``created`` counts them all.
    def texture(self, data: np.ndarray, linear: bool = True) -> moderngl.Texture:
        """A 2D texture of an (h, w, c) float32 or uint8 array: row 0 of the array is texture row 0 (v = 0),
        LINEAR (or NEAREST) filtering, CLAMP_TO_EDGE, no mipmaps."""
        h, w, c = data.shape
        dtype = "f1" if data.dtype == np.uint8 else "f4"
        tex = self.ctx.texture((w, h), c, np.ascontiguousarray(data).tobytes(), dtype=dtype, alignment=1)
        self._sampling(tex, linear)
        return tex

    def texture_array(self, data: np.ndarray) -> moderngl.TextureArray:
        """A float32 texture array of a (layers, h, w, c) array, sampled like :meth:`texture`."""
        n, h, w, c = data.shape
        tex = self.ctx.texture_array((w, h, n), c, np.ascontiguousarray(data, np.float32).tobytes(), dtype="f4",
                                     alignment=1)
        self._sampling(tex, True)
        return tex

    def _sampling(self, tex: Any, linear: bool) -> None:
        f = moderngl.LINEAR if linear else moderngl.NEAREST
        tex.filter = (f, f)
        tex.repeat_x = tex.repeat_y = False
        self.created += 1

    def buffer(self, data: bytes | None = None, reserve: int = 0) -> moderngl.Buffer:
        self.created += 1
        return self.ctx.buffer(data, reserve=reserve) if data is not None else self.ctx.buffer(reserve=reserve)

    def vertex_array(self, program: moderngl.Program, content: list, index: moderngl.Buffer | None = None
                     ) -> moderngl.VertexArray:
        self.created += 1
        return self.ctx.vertex_array(program, content, index, index_element_size=4)


def column_major(m: np.ndarray) -> np.ndarray:
    """A matrix's float32 values in GL's column-major order."""
    return np.ascontiguousarray(np.asarray(m, np.float64).T, np.float32)


def set_uniforms(program: moderngl.Program, **values: Any) -> None:
    """Write uniforms that the program has (the linker drops unused ones), converted to the uniform's own type
    (int32 for ints, bools and samplers, float32 otherwise); arrays are flattened and cut to the active size."""
    for name, value in values.items():
        u = program.get(name, None)
        if u is None:
            continue
        a = np.asarray(value, np.int32 if u.fmt.endswith("i") else np.float32)
        data = np.ascontiguousarray(a).tobytes()
        u.write(data[:u.array_length * u.dimension * 4])


def float_texture(ctx: moderngl.Context, image: np.ndarray) -> moderngl.Texture:
    """An H×W float32 image as an R32F texture sampled as the CPU samples: LINEAR, clamped to the edge."""
    h, w = image.shape
    tex = ctx.texture((w, h), 1, np.ascontiguousarray(image, np.float32).tobytes(), dtype="f4", alignment=1)
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = False
    return tex


class FloatTarget:
    """An offscreen framebuffer of ``attachments`` float colour textures (``components`` channels each,
    NEAREST; fragment outputs 0, 1, …) and a depth buffer, remade only when the size changes."""

    def __init__(self, ctx: moderngl.Context, components: int = 4, attachments: int = 1) -> None:
        self.ctx, self.components, self.attachments = ctx, components, attachments
        self._objects: tuple[list[moderngl.Texture], moderngl.Renderbuffer, moderngl.Framebuffer] | None = None

    def of(self, width: int, height: int) -> tuple[moderngl.Texture, moderngl.Framebuffer]:
        """The first colour texture and the framebuffer for a width × height image (bound)."""
        if self._objects is None or self._objects[0][0].size != (width, height):
            colours = [self.ctx.texture((width, height), self.components, dtype="f4")
                       for _ in range(self.attachments)]
            for colour in colours:
                colour.filter = (moderngl.NEAREST, moderngl.NEAREST)
            depth = self.ctx.depth_renderbuffer((width, height))
            fbo = self.ctx.framebuffer(colours, depth)
            fbo.use()  # bind the new one before deleting the old (moderngl re-binds the last used)
            self.release()
            self._objects = (colours, depth, fbo)
        return self._objects[0][0], self._objects[2]

    def release(self) -> None:
        if self._objects is not None:
            colours, depth, fbo = self._objects
            for obj in (fbo, depth, *colours):
                obj.release()
            self._objects = None
