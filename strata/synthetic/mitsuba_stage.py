"""A multi-view light stage rendered by Mitsuba 3: ground truth for the scan route (thesis §6.2).

An object (a triangle mesh in its scan's frame: the Stanford bunny, or the small generated :func:`bumpy_sphere`)
is rendered by Mitsuba 3's path tracer (CPU variant ``scalar_rgb``; Mitsuba is an optional dependency, pinned in
``requirements-optional.lock``) from a few perspective views under many distant lights, and written as a native
lit capture folder: ``images/`` (sRGB 8-bit), ``masks/`` (the object's coverage), ``cameras.json`` (OpenCV, in
the scan's frame) and ``lights.json`` (each photo's light in *its* camera's coordinates, toward the light).

**Scene.** Diffuse (Lambertian) material with a procedural albedo ρ(X) (a smooth 3D pattern over the object's
bounding box, stored as Mitsuba vertex colours and interpolated over the triangles), smooth vertex normals,
one directional emitter of irradiance E at a time and nothing else, so a photo is
L(x) = ρ(X) E max(0, n·l) V(X, l) / π, with V the cast shadow: the appearance depends on the light, not on the
view, which is what lets the scan route merge the views of one light (:mod:`strata.model.scan_model`). The
``direct`` integrator samples the (delta) emitter once per path, so the only noise is the pixel's box filter
over ``spp`` sub-pixel samples.

**Geometry of the stage.** The views look at the object's bounding-box centre c from a distance of
``distance`` bounding radii, at azimuths spread evenly over ``view_spread_deg`` about the ``front`` axis and at
``view_elevation_deg`` above it (``up`` is the object's up). The lights are a Fibonacci spiral in a cone of
``light_cone_deg`` about the front axis tilted ``light_tilt_deg`` up, so every light is on every camera's side
of the object (the native reader's horizon rule, z ≤ 0.1 in each camera's coordinates). The last
``test_lights`` lights (every ``spiral`` index ≡ 0 mod ``lights // test_lights``) and the views in
``test_views`` are held out; ``mitsuba_stage.json`` records the split, the world light directions and the
albedo pattern.

**Camera frames.** Mitsuba's camera looks along its local +z with +y up and +x to the image's left; OpenCV's
has x right, y down, z forward. So the sensor's ``to_world`` is [−r₀ | −r₁ | r₂ | C], with r_k the rows of R
and C the centre, and its horizontal field of view is 2 atan(W / 2f) (principal point at the image centre).
A directional emitter's ``to_world`` maps +z to the direction light *travels*, −l.

**Matte sphere** (``sphere=True``): a diffuse grey sphere beside the object, for light estimation; it is
removed from the masks (every pixel whose ray meets it is 0), so the masks stay the object's.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from strata.core.camera import Camera, intrinsics, look_at
from strata.core.colour import linear_to_srgb8
from strata.core.errors import InputError
from strata.core.images import write_png
from strata.core.mesh import TriangleMesh
from strata.core.outputs import atomic_path

VARIANT = "scalar_rgb"
INFO_FILE = "mitsuba_stage.json"
HORIZON = 0.1  # the native reader refuses a light more than this below a camera's horizon


@dataclass(frozen=True)
class StageConfig:
    """The stage: image ``size`` (W, H), ``views`` and ``lights`` counts, samples per pixel, the layout angles
    (degrees), the emitters' irradiance, which lights and views are held out, and an optional matte sphere."""

    size: tuple[int, int] = (160, 120)
    views: int = 4
    lights: int = 48
    spp: int = 4
    view_spread_deg: float = 50.0
    view_elevation_deg: float = 10.0
    light_cone_deg: float = 60.0
    light_tilt_deg: float = 20.0
    distance: float = 4.0  # camera distance in bounding radii
    margin: float = 1.1  # the bounding sphere fills 1 / margin of the image's height
    irradiance: float = 3.0
    front: tuple[float, float, float] = (0.0, 0.0, 1.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    test_lights: int = 8
    test_views: tuple[int, ...] = ()
    sphere: bool = False


def mitsuba_unavailable() -> str | None:
    """Why Mitsuba 3 cannot render here (not installed, or no ``scalar_rgb`` variant), or None."""
    try:
        import mitsuba
    except ImportError as exc:
        return f"Mitsuba 3 is not installed (optional: pip install -r requirements-optional.lock): {exc}"
    if VARIANT not in mitsuba.variants():
        return f"Mitsuba {mitsuba.__version__} has no {VARIANT} variant (it has {', '.join(mitsuba.variants())})"
    return None


def _mitsuba() -> ModuleType:
    reason = mitsuba_unavailable()
    if reason is not None:
        raise InputError("mitsuba", "import", reason)
    import mitsuba as mi

    mi.set_variant(VARIANT)
    return mi


def bumpy_sphere(subdivisions: int = 4, bumps: float = 0.12) -> TriangleMesh:
    """A small closed test object (an icosphere, 20·4^s faces, with radial bumps and dents of relative height
    ``bumps``): concave places that shadow each other and detail a decimated base misses."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    p = np.asarray(ico.vertices, np.float64)
    relief = np.sin(5 * p[:, 0]) * np.sin(4 * p[:, 1] + 1) * np.cos(3 * p[:, 2])
    return TriangleMesh((p * (1 + bumps * relief)[:, None]).astype(np.float32), np.asarray(ico.faces, np.int32))


def procedural_albedo(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Linear RGB albedo (n, 3) at points (n, 3): a warm base modulated by smooth stripes over the box [lo, hi]
    (about three periods across it, coarse enough for a texture at the photos' resolution)."""
    s = (np.asarray(points, np.float64) - lo) / np.maximum(hi - lo, 1e-12)
    pattern = 0.5 + 0.5 * np.sin(2 * np.pi * (3 * s[:, 0] + 1.5 * s[:, 1])) * np.cos(2 * np.pi * 2 * s[:, 2])
    tint = np.stack([0.35 + 0.45 * pattern, 0.30 + 0.30 * pattern, 0.20 + 0.15 * (1 - pattern)], axis=1)
    return np.clip(tint, 0.02, 0.95)


def _frame(config: StageConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit front, up (made orthogonal to front) and side = up × front axes of the stage."""
    front = np.asarray(config.front, np.float64)
    front /= np.linalg.norm(front)
    up = np.asarray(config.up, np.float64) - np.dot(config.up, front) * front
    up /= np.linalg.norm(up)
    return front, up, np.cross(up, front)


def _bounding_sphere(mesh: TriangleMesh) -> tuple[np.ndarray, float]:
    lo, hi = mesh.bounds()
    centre = (lo.astype(np.float64) + hi) / 2
    return centre, float(np.linalg.norm(mesh.positions - centre, axis=1).max())


def stage_cameras(mesh: TriangleMesh, config: StageConfig = StageConfig()) -> list[Camera]:
    """The stage's perspective cameras (OpenCV, the mesh's frame), named ``view{i}``."""
    front, up, side = _frame(config)
    centre, radius = _bounding_sphere(mesh)
    width, height = config.size
    distance = config.distance * radius
    reach = radius * (1.8 if config.sphere else 1.0)  # the sphere stands beside the object: frame both
    focal = 0.5 * height * math.sqrt(distance**2 - reach**2) / (reach * config.margin)
    K = intrinsics(focal, width, height)
    elevation = math.radians(config.view_elevation_deg)
    cameras = []
    for i in range(config.views):
        azimuth = 0.0 if config.views == 1 else math.radians(config.view_spread_deg) * (i / (config.views - 1) - 0.5)
        direction = math.cos(elevation) * (math.cos(azimuth) * front + math.sin(azimuth) * side) \
            + math.sin(elevation) * up
        cameras.append(look_at(centre + distance * direction, centre, up, K, width, height, f"view{i}"))
    return cameras


def stage_lights(config: StageConfig = StageConfig()) -> np.ndarray:
    """World light directions (lights, 3), unit, toward the light: a Fibonacci spiral over the cone of
    ``light_cone_deg`` about the front axis tilted ``light_tilt_deg`` toward up (even cover of the cap)."""
    front, up, side = _frame(config)
    tilt = math.radians(config.light_tilt_deg)
    axis = math.cos(tilt) * front + math.sin(tilt) * up
    other = np.cross(axis, side)
    k = np.arange(config.lights) + 0.5
    cos_cone = math.cos(math.radians(config.light_cone_deg))
    z = 1 - (1 - cos_cone) * k / config.lights  # uniform in solid angle over the cap
    phi = k * math.pi * (3 - math.sqrt(5))
    r = np.sqrt(np.maximum(1 - z**2, 0))
    d = z[:, None] * axis + (r * np.cos(phi))[:, None] * side + (r * np.sin(phi))[:, None] * other
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def held_out_lights(config: StageConfig) -> np.ndarray:
    """Indices of the held-out lights: every (lights // test_lights)-th of the spiral, spread over the cap."""
    if config.test_lights <= 0:
        return np.zeros(0, np.int64)
    step = max(config.lights // config.test_lights, 1)
    return np.arange(step // 2, config.lights, step)[:config.test_lights]


def _sensor(mi: ModuleType, camera: Camera, spp: int) -> dict:
    to_world = np.eye(4)
    to_world[:3, 0], to_world[:3, 1], to_world[:3, 2] = -camera.R[0], -camera.R[1], camera.R[2]
    to_world[:3, 3] = camera.centre
    fov = math.degrees(2 * math.atan(camera.width / (2 * camera.K[0, 0])))
    return {"type": "perspective", "fov": fov, "fov_axis": "x", "to_world": mi.ScalarTransform4f(to_world.tolist()),
            "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height, "pixel_format": "rgba",
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp}}


def _emitter_transform(mi: ModuleType, light: np.ndarray) -> object:
    travel = -np.asarray(light, np.float64)
    helper = np.array([0.0, 1.0, 0.0]) if abs(travel[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return mi.ScalarTransform4f().look_at(origin=[0.0, 0.0, 0.0], target=travel.tolist(), up=helper.tolist())


def _mesh_shape(mi: ModuleType, mesh: TriangleMesh, albedo: np.ndarray) -> object:
    import drjit as dr

    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}})
    shape = mi.Mesh("object", len(mesh.positions), len(mesh.faces), props=props, has_vertex_normals=True,
                    has_vertex_texcoords=False)
    params = mi.traverse(shape)
    params["vertex_positions"] = dr.scalar.ArrayXf(mesh.positions.astype(np.float32).ravel())
    params["vertex_normals"] = dr.scalar.ArrayXf(mesh.vertex_normals().astype(np.float32).ravel())
    params["faces"] = dr.scalar.ArrayXu(mesh.faces.astype(np.uint32).ravel())
    params.update()
    shape.add_attribute("vertex_color", 3, dr.scalar.ArrayXf(albedo.astype(np.float32).ravel()))
    return shape


def sphere_placement(mesh: TriangleMesh, config: StageConfig) -> tuple[np.ndarray, float]:
    """The matte sphere's centre and radius: beside the object (1.45 bounding radii to the side, a little below
    and in front of its centre), a fifth of the object's radius, so it neither hides nor shadows much of it."""
    front, up, side = _frame(config)
    centre, radius = _bounding_sphere(mesh)
    return centre + radius * (1.45 * side - 0.5 * up + 0.3 * front), 0.2 * radius


def _sphere_pixels(camera: Camera, centre: np.ndarray, radius: float) -> np.ndarray:
    """H×W bool: the pixels whose viewing ray meets the sphere."""
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    origin, rays = camera.pixel_to_ray(np.column_stack([u.ravel(), v.ravel()]).astype(np.float64))
    oc = origin - centre
    b = rays @ oc
    disc = b * b - (oc @ oc - radius * radius)
    return ((disc >= 0) & (-b + np.sqrt(np.maximum(disc, 0)) > 0)).reshape(camera.height, camera.width)


def render_stage(mesh: TriangleMesh, cameras: Sequence[Camera], lights: np.ndarray,
                 config: StageConfig = StageConfig(), progress: Callable[[], object] | None = None) -> np.ndarray:
    """Linear RGBA renders (views, lights, H, W, 4) float32 of ``mesh`` (alpha: the coverage of the object and,
    with ``config.sphere``, of the sphere)."""
    mi = _mitsuba()
    lo, hi = mesh.bounds()
    albedo = procedural_albedo(mesh.positions, lo.astype(np.float64), hi.astype(np.float64))
    scene_dict = {"type": "scene", "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
                  "light": {"type": "directional", "to_world": _emitter_transform(mi, lights[0]),
                            "irradiance": {"type": "rgb", "value": float(config.irradiance)}},
                  "object": _mesh_shape(mi, mesh, albedo)}
    if config.sphere:
        centre, radius = sphere_placement(mesh, config)
        scene_dict["sphere"] = {"type": "sphere", "center": centre.tolist(), "radius": radius,
                                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}}
    for i, camera in enumerate(cameras):
        scene_dict[f"sensor{i}"] = _sensor(mi, camera, config.spp)
    scene = mi.load_dict(scene_dict)  # one scene (one BVH) for every view and light
    params = mi.traverse(scene)
    out = np.zeros((len(cameras), len(lights), config.size[1], config.size[0], 4), np.float32)
    for j, light in enumerate(lights):
        params["light.to_world"] = _emitter_transform(mi, light)
        params.update()
        for i in range(len(cameras)):
            out[i, j] = np.asarray(mi.render(scene, sensor=i, spp=config.spp, seed=j * len(cameras) + i))
            if progress is not None:
                progress()
    return out


def photo_name(view: int, light: int) -> str:
    return f"v{view}_l{light:03d}.png"


def write_mitsuba_capture(dest: str | os.PathLike, mesh: TriangleMesh, config: StageConfig = StageConfig(),
                          progress: Callable[[], object] | None = None) -> Path:
    """Render the stage (:func:`render_stage`) and write it as a native lit capture folder at ``dest``
    (atomically): every view under every light, then ``mitsuba_stage.json`` with the split and the truth."""
    mesh = mesh.validated("mesh")
    if config.views < 1 or config.lights < 3:
        raise InputError("mitsuba stage", "views/lights", f"need ≥ 1 view and ≥ 3 lights, got {config.views}, "
                         f"{config.lights}")
    cameras = stage_cameras(mesh, config)
    lights = stage_lights(config)
    for camera in cameras:  # the stage's own layout must pass the reader's horizon rule
        height = -(lights @ camera.R.T)[:, 2]
        if height.min() < -HORIZON:
            raise InputError("mitsuba stage", "light_cone_deg", f"a light is {-height.min():.2f} below "
                             f"{camera.name}'s horizon: narrow the light cone or the views' spread")
    renders = render_stage(mesh, cameras, lights, config, progress)
    sphere = sphere_placement(mesh, config) if config.sphere else None
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        entries, light_entries = [], []
        for i, camera in enumerate(cameras):
            mask = renders[i, :, ..., 3].mean(axis=0) > 0.5
            if sphere is not None:
                mask &= ~_sphere_pixels(camera, *sphere)
            for j, light in enumerate(lights):
                name = photo_name(i, j)
                write_png(tmp / "images" / name, linear_to_srgb8(renders[i, j, ..., :3]))
                write_png(tmp / "masks" / name, mask.astype(np.uint8) * 255)
                entries.append(camera.with_name(name).to_dict())
                light_entries.append({"file": name, "direction": (camera.R @ light).tolist(), "intensity": 1.0})
        (tmp / "cameras.json").write_text("[\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]\n")
        (tmp / "lights.json").write_text("[\n" + ",\n".join(json.dumps(e) for e in light_entries) + "\n]\n")
        import mitsuba

        info = {"views": [c.name for c in cameras], "lights_world": lights.tolist(),
                "test_lights": held_out_lights(config).tolist(), "test_views": list(config.test_views),
                "config": asdict(config), "mitsuba": mitsuba.__version__, "variant": VARIANT,
                "albedo": "strata.synthetic.mitsuba_stage.procedural_albedo over the mesh's bounding box",
                "sphere": None if sphere is None else {"centre": sphere[0].tolist(), "radius": sphere[1]}}
        (tmp / INFO_FILE).write_text(json.dumps(info, indent=1))
    return dest


def read_stage_info(folder: str | os.PathLike) -> dict:
    """The ``mitsuba_stage.json`` of a folder written by :func:`write_mitsuba_capture`."""
    from strata.core.jsonio import read_json

    return read_json(Path(folder) / INFO_FILE)


# The small stage of the tests: seconds to render and to fit, large enough for the properties they check.
SMALL_STAGE = StageConfig(size=(96, 72), views=3, lights=20, spp=2, test_lights=4, view_spread_deg=40.0)
