"""Scenes: meshes with transforms and materials, dynamic-textured models, distant lights (thesis §2.1.3, §4.4).

Everything here is shared by the CPU reference (:mod:`strata.render.software`) and the GPU techniques
(:mod:`strata.render.gpu`), so both evaluate the same equations.

**Transforms.** Each object's ``transform`` is a 4×4 similarity, model → world: X = s R x + t (rotation R,
uniform scale s > 0, translation t). A world direction d is d_model = Rᵀ d in the model's frame; the camera
centre C is c_model = Rᵀ (C − t) / s.

**Ordinary materials** (§2.1.3), lit by distant lights l_j of colour I_j and an ambient light I_a, in linear RGB:

    I = k_a I_a ρ + Σ_j I_j [ k_d ρ max(n·l_j, 0) + k_s max(r_j·v, 0)^α · [n·l_j > 0] ],

with ρ the albedo (``colour`` times the texture at the pixel's UV, if any), n the interpolated unit normal,
v the unit vector toward the camera, r_j = 2(n·l_j)n − l_j. k_d = k_s = 0 gives the ambient model, k_s = 0
Lambert, both non-zero Phong.

**Dynamic textures** are not lit: their appearance is what the photos saw. Their coefficients are looked up
at a direction in the model's frame — toward the camera (``parameter`` "view") or toward the scene's first
light ("light") — taken at one of three granularities (§4.4, Fig. 4.1):

* ``object``: one direction for the whole object, from its bounding-box centre;
* ``vertex``: the direction at each vertex; the looked-up coefficients are interpolated over each triangle;
* ``pixel``: the direction at each pixel's surface point (the ray from the camera centre through the pixel).

For a distant light the three coincide; for a view direction they differ when the camera is near.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.model.displacement_bake import DisplacementMap
from strata.model.dynamic_model import DynamicModel

Granularity = Literal["object", "vertex", "pixel"]
GRANULARITIES: tuple[Granularity, ...] = ("object", "vertex", "pixel")


@dataclass(frozen=True, eq=False)
class Material:
    """An ordinary material: linear RGB albedo ``colour``, an optional linear RGB texture (H×W×3 float32)
    multiplying it, and the coefficients of the ambient / Lambert / Phong equation."""

    colour: tuple[float, float, float] = (0.8, 0.8, 0.8)
    texture: np.ndarray | None = None
    ambient: float = 0.2
    diffuse: float = 0.8
    specular: float = 0.0
    shininess: float = 32.0


@dataclass(frozen=True, eq=False)
class DirectionalLight:
    """A distant light: unit ``direction`` (world) pointing toward it, linear RGB ``colour``."""

    direction: np.ndarray
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A mesh placed in the world, drawn with an ordinary ``material``; when ``model`` is set, with its dynamic
    texture (then ``mesh`` is the model's mesh); when ``displacement`` is set, ray cast as that displacement
    map's surface (then ``mesh`` is the map's base), Lambert-shaded by its normal map, or, with ``model`` too,
    coloured by that dynamic texture at the hit (three tiers)."""

    mesh: TriangleMesh
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))
    material: Material = field(default_factory=Material)
    model: DynamicModel | None = None
    name: str = ""
    displacement: DisplacementMap | None = None

    @classmethod
    def dynamic(cls, model: DynamicModel, transform: np.ndarray | None = None, name: str = "") -> SceneObject:
        return cls(model.mesh, np.eye(4) if transform is None else np.asarray(transform, np.float64), model=model,
                   name=name)

    @classmethod
    def displaced(cls, dmap: DisplacementMap, transform: np.ndarray | None = None, name: str = "",
                  appearance: DynamicModel | None = None) -> SceneObject:
        """A displacement-mapped object; with ``appearance`` (a dynamic texture over the same base mesh), a
        three-tier one (thesis §6.2): the texture is looked up where the ray hits the displaced surface."""
        return cls(dmap.base, np.eye(4) if transform is None else np.asarray(transform, np.float64), name=name,
                   displacement=dmap, model=appearance)

    def camera_in_model_frame(self, camera: Camera) -> tuple[Camera, float]:
        """The camera that sees the model frame as ``camera`` sees the world, and the scale s that turns its
        depths back into the world camera's: with X = s Q x + T, x_c = R X + t = s (R Q x + (R T + t) / s)."""
        q, s = self.rotation, self.scale
        r = camera.R @ q
        return Camera(camera.K, r, (camera.R @ self.transform[:3, 3] + camera.t) / s, camera.width, camera.height,
                      camera.name), s

    @property
    def rotation(self) -> np.ndarray:
        return self.transform[:3, :3] / self.scale

    @property
    def scale(self) -> float:
        return float(np.cbrt(np.linalg.det(self.transform[:3, :3])))

    def world_positions(self) -> np.ndarray:
        p = self.mesh.positions.astype(np.float64)
        return p @ self.transform[:3, :3].T + self.transform[:3, 3]

    def to_model_point(self, x: np.ndarray) -> np.ndarray:
        return self.rotation.T @ (np.asarray(x, np.float64) - self.transform[:3, 3]) / self.scale

    def to_model_direction(self, d: np.ndarray) -> np.ndarray:
        v = self.rotation.T @ np.asarray(d, np.float64)
        return v / np.linalg.norm(v)


@dataclass(frozen=True, eq=False)
class Scene:
    objects: tuple[SceneObject, ...]
    lights: tuple[DirectionalLight, ...] = ()
    ambient: tuple[float, float, float] = (1.0, 1.0, 1.0)
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)  # the world's up, for cameras that frame or orbit the scene

    def validated(self, source: object = "scene") -> Scene:
        """The scene, or :class:`InputError` naming the first object or light that is unusable."""
        if not self.objects:
            raise InputError(source, "objects", "the scene has no objects")
        rigid = similarities([obj.transform for obj in self.objects])
        for i, obj in enumerate(self.objects):
            where = f"objects[{i}]" + (f" ({obj.name})" if obj.name else "")
            if rigid[i] is None:
                raise InputError(source, f"{where}.transform", "expected a finite 4×4 matrix")
            if not rigid[i]:
                raise InputError(source, f"{where}.transform", "must be a rotation, a uniform positive scale and a "
                                 "translation")
            if obj.model is not None and obj.displacement is not None and (
                    obj.model.mesh.faces.shape != obj.mesh.faces.shape or obj.model.mesh.uvs is None
                    or obj.model.mesh.uvs.shape != obj.mesh.uvs.shape):
                raise InputError(source, f"{where}.model", "a displaced object's dynamic texture must cover its base "
                                 "mesh (the same faces and texture coordinates)")
            if obj.model is not None and obj.mesh.uvs is None:
                raise InputError(source, f"{where}.mesh", "a dynamic-textured mesh needs texture coordinates")
            if obj.model is not None and obj.model.parameter == "light" and not self.lights:
                raise InputError(source, "lights", f"{where} is relightable but the scene has no light")
            if obj.material.texture is not None and obj.mesh.uvs is None:
                raise InputError(source, f"{where}.material.texture", "a textured mesh needs texture coordinates")
        for j, light in enumerate(self.lights):
            d = np.asarray(light.direction, dtype=np.float64)
            if d.shape != (3,) or not np.isfinite(d).all() or abs(np.linalg.norm(d) - 1) > 1e-4:
                raise InputError(source, f"lights[{j}].direction", "expected a unit 3-vector")
        return self

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        points = np.concatenate([obj.world_positions() for obj in self.objects])
        return points.min(axis=0), points.max(axis=0)


def bounding_spheres(objects: Sequence[SceneObject]) -> tuple[np.ndarray, np.ndarray]:
    """World centres (k, 3) and radii (k,) of spheres around the objects' meshes: each mesh box's centre and half
    diagonal, placed by the object's transform (each mesh's box found once, however many objects share it)."""
    boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for obj in objects:
        if id(obj.mesh) not in boxes:
            boxes[id(obj.mesh)] = obj.mesh.bounds()
    lo, hi = (np.array([boxes[id(obj.mesh)][i] for obj in objects], np.float64) for i in (0, 1))
    m, scale = transforms_and_scales(objects)
    centre = np.einsum("kij,kj->ki", m[:, :3, :3], (lo + hi) / 2) + m[:, :3, 3]
    return centre, scale * np.linalg.norm(hi - lo, axis=1) / 2


def transforms_and_scales(objects: Sequence[SceneObject]) -> tuple[np.ndarray, np.ndarray]:
    """Every object's transform (k, 4, 4) float64 and its uniform scale (k,) (:attr:`SceneObject.scale`), all at
    once."""
    m = np.asarray([obj.transform for obj in objects], np.float64)
    return m, np.cbrt(np.linalg.det(m[:, :3, :3]))


def _matrix(value: object) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return np.empty(0)


def similarities(transforms: list) -> list[bool | None]:
    """Per transform: None unless a finite 4×4 matrix, else whether it is a similarity (module docstring:
    rotation, uniform positive scale, translation), checked for all at once."""
    arrays = [_matrix(t) for t in transforms]
    square = [a.shape == (4, 4) for a in arrays]
    out: list[bool | None] = [None] * len(arrays)
    if not any(square):
        return out
    m = np.stack([a for a, ok in zip(arrays, square, strict=True) if ok])
    finite = np.isfinite(m).all(axis=(1, 2))
    m = np.where(finite[:, None, None], m, np.eye(4))
    a = m[:, :3, :3]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.cbrt(np.linalg.det(a))
        gram = np.einsum("kji,kjl->kil", a, a) / (s**2)[:, None, None]
        rigid = (s > 0) & (np.abs(gram - np.eye(3)).max(axis=(1, 2)) <= 1e-4) & \
            (np.abs(m[:, 3] - [0, 0, 0, 1]).max(axis=1) == 0)
    for i, j in enumerate(np.flatnonzero(square)):
        out[j] = bool(rigid[i]) if finite[i] else None
    return out


def single_model_scene(model: DynamicModel, light: np.ndarray | None = None) -> Scene:
    """One dynamic-textured model at the origin, lit (if it is relightable) from world direction ``light``."""
    lights = () if light is None else (DirectionalLight(np.asarray(light, np.float64) / np.linalg.norm(light)),)
    return Scene((SceneObject.dynamic(model),), lights)


def model_direction(obj: SceneObject, scene: Scene, camera: Camera, points: np.ndarray) -> np.ndarray:
    """Unit model-frame lookup directions (m, 3) of ``obj``'s dynamic texture at model-frame ``points`` (m, 3)."""
    if obj.model.parameter == "light":
        return np.tile(obj.to_model_direction(scene.lights[0].direction), (len(points), 1))
    d = obj.to_model_point(camera.centre) - np.asarray(points, np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def object_direction(obj: SceneObject, scene: Scene, camera: Camera) -> np.ndarray:
    """The one direction (3,) of ``granularity="object"``: from the bounding-box centre."""
    lo, hi = obj.mesh.bounds()
    return model_direction(obj, scene, camera, ((lo + hi) / 2.0)[None])[0]


def front_camera(size: tuple[int, int], distance: float = 4.0) -> Camera:
    """The camera that sees the quad of an H×W fixed-camera model (:func:`strata.model.relightable.image_quad`)
    pixel for pixel: on the +z axis looking down −z, image x along +x, image y along −y, each pixel centre on a
    texel centre."""
    h, w = size
    focal = distance * max(w, h)
    K = np.array([[focal, 0.0, (w - 1) / 2], [0.0, focal, (h - 1) / 2], [0.0, 0.0, 1.0]])
    R = np.diag([1.0, -1.0, -1.0])
    return Camera(K, R, -R @ np.array([0.0, 0.0, distance]), w, h)


def framing_camera(scene: Scene, width: int, height: int, direction: tuple[float, float, float] | None = None,
                   fov_degrees: float = 40.0) -> Camera:
    """A camera looking at the scene's bounding-box centre from ``direction`` (world; default: a little above
    the front, judged by ``scene.up``), far enough that the bounding sphere fills the narrower field of view."""
    lo, hi = scene.bounds()
    centre, radius = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    up = np.asarray(scene.up, np.float64)
    if direction is None:
        front = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
        direction = front + 0.35 * up
    d = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    focal = 0.5 * min(width, height) / np.tan(np.radians(fov_degrees) / 2)
    distance = radius / np.sin(np.radians(fov_degrees) / 2)
    if abs(d @ up) > 0.99:  # looking along the up axis: any perpendicular will do for the image's up
        up = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    return look_at(centre + distance * d, centre, up, intrinsics(focal, width, height), width, height, "view.png")
