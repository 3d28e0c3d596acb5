"""Test models and scenes for the GPU renderer, and the agreement measure against the CPU reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from lit_captures import relief_capture

from strata.capture.camera import Camera, intrinsics, look_at
from strata.colour import linear_to_srgb8, srgb_to_linear
from strata.eval.relight import psnr, to_surface_frame
from strata.model.direction_lut import build_lut, fit
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import ChannelBasis, DynamicTexture, DynamicTextureConfig
from strata.model.mesh import quad, uv_sphere
from strata.model.procedural import fibonacci_sphere
from strata.model.relightable import fit_relightable
from strata.render import software
from strata.render.scene import DirectionalLight, Material, Scene, SceneObject, front_camera, single_model_scene

LIGHT = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])


def relief_model(size: int = 64) -> DynamicModel:
    """A relightable fixed-camera model of the Lambertian relief, as its file gives it back."""
    photos, lights = relief_capture(count=16, size=size)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    return fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(6, 2, 2))).stored()


def smooth_planes(rng: np.random.Generator, count: int, shape: tuple[int, int], amplitude: float) -> np.ndarray:
    """``count`` smooth random images: sums of a few low-frequency waves with random phases."""
    y, x = np.mgrid[0:shape[0], 0:shape[1]] / np.array(shape)[:, None, None]
    out = np.zeros((count, *shape), np.float32)
    for i in range(count):
        for _ in range(3):
            fx, fy = rng.integers(1, 4, 2)
            ph = rng.uniform(0, 2 * np.pi, 2)
            # whole periods in x: the sphere's seam column u = 0 ≡ 1 matches
            out[i] += amplitude / 3 * np.sin(2 * np.pi * fx * x + ph[0]) * np.cos(np.pi * fy * y + ph[1])
    return out


def view_dependent_model(basis: tuple[int, int, int] = (6, 2, 2), size: tuple[int, int] = (32, 64),
                         factors: tuple[int, int, int] = (1, 2, 2), seed: int = 1, lut_resolution: int = 16
                         ) -> DynamicModel:
    """A view-dependent dynamic texture on a UV sphere: smooth random planes, a sphere-domain table of smooth
    functions of the view direction; as stored."""
    rng = np.random.default_rng(seed)
    channels = []
    for c, (k, f) in enumerate(zip(basis, factors, strict=True)):
        shape = (-(-size[0] // f), -(-size[1] // f))
        mean = smooth_planes(rng, 1, shape, 0.15)[0] + (0.45 if c == 0 else 0.0)
        channels.append(ChannelBasis(mean, smooth_planes(rng, k, shape, 0.2 if c == 0 else 0.08),
                                     np.zeros((1, k), np.float32), np.ones(k), f))
    texture = DynamicTexture(tuple(channels), size)
    k = sum(basis)
    lut = None
    if k:
        dirs = fibonacci_sphere(48)
        a = 3.0 * rng.normal(size=(3, k))  # fast enough in direction that the granularities differ
        values = np.sin(dirs @ a) + 0.3 * (dirs[:, :1] * dirs[:, 1:2])
        lut = build_lut(fit(dirs, values), lut_resolution, "sphere")
    return DynamicModel(uv_sphere(1.0, 8, 16), texture, lut, "view").stored()  # coarse: vertex ≠ pixel


def checker(shape: tuple[int, int]) -> np.ndarray:
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    base = 0.35 + 0.5 * (((x // 4) + (y // 4)) % 2)
    return np.dstack([base, 0.6 * base + 0.2 * y / shape[0], 0.8 - 0.5 * base]).astype(np.float32)


def translation(x: float, y: float, z: float, scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] *= scale
    m[:3, 3] = x, y, z
    return m


def mixed_scene(model: DynamicModel) -> Scene:
    """The dynamic sphere beside a textured Phong sphere, in front of a Lambert quad."""
    rot = np.eye(4)
    c, s = np.cos(0.4), np.sin(0.4)
    rot[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    objects = (
        SceneObject.dynamic(model, translation(-1.1, 0, 0) @ rot, "dynamic"),
        SceneObject(uv_sphere(1.0, 16, 32), translation(1.1, 0, 0, 0.8),
                    Material((1.0, 0.9, 0.8), checker((16, 32)), 0.2, 0.6, 0.4, 20.0), name="phong"),
        SceneObject(quad(6, 4), translation(0, 0, -1.5), Material((0.5, 0.7, 0.4), None, 0.3, 0.7), name="floor"),
    )
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    return Scene(objects, (DirectionalLight(light, (0.9, 0.9, 1.0)),), (0.4, 0.4, 0.4), (0.05, 0.1, 0.2))


def oblique_camera(width: int = 128, height: int = 96, distance: float = 2.2) -> Camera:
    eye = distance * np.array([0.45, -0.35, 0.82])
    return look_at(eye, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], intrinsics(1.4 * width, width, height), width, height)


def near_camera(width: int = 128, height: int = 96) -> Camera:
    """A close camera on a sphere at the origin, off-centre principal point: the three granularities differ."""
    K = intrinsics(0.9 * width, width, height)
    K[0, 2] += 7.3
    K[1, 2] -= 4.1
    return look_at([1.6, -1.9, 1.2], [0, 0, 0], [0, 0, 1], K, width, height)


@dataclass(frozen=True)
class Case:
    name: str
    scene: Scene
    camera: Camera


def cases() -> dict[str, Case]:
    """The synthetic cases of the agreement test (the real buddha is :func:`buddha_case`)."""
    relief = relief_model()
    sphere = view_dependent_model()
    out = [Case("relief, front camera", single_model_scene(relief, LIGHT), front_camera(relief.texture.size)),
           Case("relief, oblique camera", single_model_scene(relief, LIGHT), oblique_camera()),
           Case("view sphere, near camera", single_model_scene(sphere), near_camera()),
           Case("mixed scene", mixed_scene(sphere), look_at([0.5, -5.0, 2.5], [0, 0, -0.3], [0, 0, 1],
                                                             intrinsics(150, 160, 120), 160, 120))]
    return {c.name: c for c in out}


@dataclass(frozen=True)
class Agreement:
    psnr: float
    depth_error: float  # max relative camera-z error where both are set
    mask_agreement: float  # fraction of pixels whose coverage agrees


def agreement(gpu: software.Frame, cpu: software.Frame) -> Agreement:
    both = gpu.mask & cpu.mask
    p = psnr(linear_to_srgb8(gpu.colour), linear_to_srgb8(cpu.colour), np.ones(both.shape, bool))
    rel = np.abs(gpu.depth[both] - cpu.depth[both]) / cpu.depth[both]
    return Agreement(p, float(rel.max()) if rel.size else 0.0, float(np.mean(gpu.mask == cpu.mask)))


def buddha_case(folder, step: int = 4) -> Case:
    """The UW buddha, box-downsampled by ``step`` in linear light, fitted as a relightable model (6/2/2)."""
    from strata.capture.formats import load_capture
    from strata.model.dynamic_texture import downsample_box

    capture = load_capture(folder)
    photos = [srgb_to_linear(capture.image(i)[..., :3] / 255.0) for i in range(len(capture))]
    small = np.stack([np.dstack([downsample_box(p[..., c], None, step)[0] for c in range(3)]) for p in photos])
    lights = to_surface_frame(np.array([light.direction for light in capture.lights]))
    model = fit_relightable(small.astype(np.float32), lights, DynamicTextureConfig(basis=(6, 2, 2))).stored()
    return Case("buddha", single_model_scene(model, LIGHT), front_camera(model.texture.size))


def tall_model(k: int) -> DynamicModel:
    """A 2×2 model with ``k`` Y basis images (zero) and a constant table: cheap, and as many coefficients as
    a limit test needs."""
    from strata.model.direction_lut import DirectionLUT

    z = np.zeros((2, 2), np.float32)
    chans = (ChannelBasis(z + 0.5, np.zeros((k, 2, 2), np.float32), np.zeros((1, k)), np.ones(k), 1),
             *(ChannelBasis(np.zeros((1, 1), np.float32), np.zeros((0, 1, 1), np.float32), np.zeros((1, 0)),
                            np.ones(0), 2) for _ in range(2)))
    return DynamicModel(quad(1, 1), DynamicTexture(chans, (2, 2)), DirectionLUT(np.zeros((2, 2, k), np.float32),
                                                                                 "hemisphere"), "light")


def wide_model(width: int) -> DynamicModel:
    """A one-row model ``width`` texels wide, no basis images."""
    chans = tuple(ChannelBasis(np.full((1, -(-width // f)), 0.3, np.float32), np.zeros((0, 1, -(-width // f)),
                               np.float32), np.zeros((1, 0)), np.ones(0), f) for f in (1, 2, 2))
    return DynamicModel(quad(1, 1), DynamicTexture(chans, (1, width)), None, "light")
