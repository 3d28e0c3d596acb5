"""Procedural view-dependent models: a glossy painted sphere or tile whose dynamic texture is fitted to its own
texture-space appearance under many view directions (ch. 4). Made from nothing, for the demo, tests and
benchmarks; :meth:`GlossyModel.appearance` is its exact appearance, the ground truth of those renders.

**Shapes.** ``sphere``: :func:`strata.core.mesh.uv_sphere`, whose unit normal at texture coordinate (u, v) is
n = (sin θ cos φ, sin θ sin φ, cos θ) with φ = 2πu, θ = πv. ``tile``: the 2 × 2 square :func:`strata.core.mesh.quad`
in the plane z = 0, n = (0, 0, 1) — two triangles, so per-vertex parameters are as coarse as they get.

**Appearance.** Seen from the unit direction d (surface → viewer) under a fixed distant light l (model frame),
the linear RGB radiance at (u, v) is

    c(u, v, d) = ρ(u, v) (a + (1 − a) max(n·l, 0)) + k_s max(n·h, 0)^s [n·l > 0],   h = (l + d)/|l + d|,

with a painted albedo ρ (bands in φ and θ) — a Blinn–Phong highlight that moves over the surface as the viewer
moves: the view dependence a dynamic texture over view directions has to capture.

**Fit.** Texture-space images c(·, ·, d_i) for ``views`` directions d_i on a Fibonacci sphere (equal-area:
z_i = 1 − (2i + 1)/n, azimuth i·γ with the golden angle γ = π(3 − √5)), a dynamic texture fitted to them
(:mod:`strata.model.dynamic_texture`), and its coefficients as functions of d_i baked into an octahedral LUT
over the whole sphere (:mod:`strata.model.direction_lut`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from strata.core.mesh import quad, uv_sphere
from strata.model.direction_lut import DirectionLUT, build_lut, fit
from strata.model.dynamic_model import DynamicModel, Parameter
from strata.model.dynamic_texture import ChannelBasis, DynamicTexture, DynamicTextureConfig, fit_dynamic_texture


def fibonacci_sphere(count: int) -> np.ndarray:
    """``count`` unit directions (count, 3) spread evenly over the sphere."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


@dataclass(frozen=True)
class GlossyModel:
    """Options: shape, texture size (H, W), sphere tessellation (rings, segments), training views, basis counts,
    LUT resolution, the light (model frame), ambient fraction a, highlight strength k_s and exponent s."""

    shape: Literal["sphere", "tile"] = "sphere"
    size: tuple[int, int] = (64, 128)
    rings: int = 16
    segments: int = 32
    views: int = 192
    basis: tuple[int, int, int] = (16, 4, 4)
    lut_resolution: int = 48
    light: tuple[float, float, float] = (0.48, 0.36, 0.8)
    ambient: float = 0.25
    specular: float = 0.6
    exponent: float = 8.0

    def albedo(self, uv: np.ndarray) -> np.ndarray:
        phi, theta = 2 * np.pi * uv[..., 0], np.pi * uv[..., 1]
        stripe = 0.5 + 0.5 * np.sin(6 * phi)
        band = 0.5 + 0.5 * np.cos(5 * theta)
        return np.stack([0.15 + 0.7 * stripe, 0.2 + 0.5 * band, 0.25 + 0.5 * (1 - stripe) * band], axis=-1)

    def appearance(self, uv: np.ndarray, view: np.ndarray) -> np.ndarray:
        """Linear RGB (..., 3) at texture coordinates ``uv`` (..., 2) seen from unit directions ``view`` (..., 3)."""
        n = self.normal(uv)
        light = np.asarray(self.light) / np.linalg.norm(self.light)
        n_dot_l = n @ light
        half = light + np.asarray(view, dtype=np.float64)
        half /= np.linalg.norm(half, axis=-1, keepdims=True)
        highlight = np.where(n_dot_l > 0, np.maximum(np.einsum("...i,...i->...", n, half), 0.0) ** self.exponent, 0)
        diffuse = self.ambient + (1 - self.ambient) * np.maximum(n_dot_l, 0.0)
        return (self.albedo(uv) * diffuse[..., None] + self.specular * highlight[..., None]).astype(np.float32)

    def normal(self, uv: np.ndarray) -> np.ndarray:
        if self.shape == "tile":
            return np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*uv.shape[:-1], 3))
        phi, theta = 2 * np.pi * uv[..., 0], np.pi * uv[..., 1]
        return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)

    def texel_uvs(self) -> np.ndarray:
        h, w = self.size
        return np.stack(np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h), axis=-1)

    def build(self) -> DynamicModel:
        """Fit the dynamic texture to ``views`` texture-space images and bake its view LUT."""
        views = fibonacci_sphere(self.views)
        uv = self.texel_uvs()
        texture = fit_dynamic_texture(lambda i: self.appearance(uv, np.broadcast_to(views[i], (*self.size, 3))),
                                      len(views), DynamicTextureConfig(basis=self.basis))
        coefficients = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
        lut = build_lut(fit(views, coefficients), self.lut_resolution, "sphere")
        mesh = quad(2.0, 2.0) if self.shape == "tile" else uv_sphere(1.0, self.rings, self.segments)
        return DynamicModel(mesh, texture, lut, "view")


def random_dynamic_model(basis: tuple[int, int, int], size: tuple[int, int] = (256, 256), seed: int = 0,
                         parameter: Parameter = "view", lut_resolution: int = 16) -> DynamicModel:
    """A dynamic model on the unit UV sphere with exactly ``basis`` planes per channel of smooth random content
    and a smooth random LUT: for benchmarks, where the counts matter and the appearance does not."""
    rng = np.random.default_rng(seed)
    h, w = size
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    channels = []
    for c, (k, factor) in enumerate(zip(basis, (1, 2, 2), strict=True)):
        ch, cw = -(-h // factor), -(-w // factor)
        yy, xx = y[::factor, ::factor][:ch, :cw], x[::factor, ::factor][:ch, :cw]
        f = rng.uniform(1, 8, size=(k + 1, 2))
        planes = np.cos(2 * np.pi * (f[:, :1, None] * xx + f[:, 1:, None] * yy)).astype(np.float32) * 0.1
        planes[0] = 0.4 if c == 0 else 0.0
        channels.append(ChannelBasis(planes[0], planes[1:], np.zeros((0, k), np.float32), np.ones(k, np.float32),
                                     factor))
    domain = "sphere" if parameter == "view" else "hemisphere"
    table = 0.5 * np.cos(np.linspace(0, 3, lut_resolution)[:, None, None] + rng.uniform(0, 6, sum(basis)))
    table = np.broadcast_to(table, (lut_resolution, lut_resolution, sum(basis))).astype(np.float32)
    return DynamicModel(uv_sphere(), DynamicTexture(tuple(channels), size), DirectionLUT(table.copy(), domain),
                        parameter)
