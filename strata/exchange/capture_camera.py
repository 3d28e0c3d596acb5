"""A fixed-camera model's place in its capture's world, as glTF nodes (format: docs/model_file.md).

A relightable model (:mod:`strata.model.image_plane`) is written as a small node tree, so glTF viewers show
the surface where the photos saw it and can look through the capture's camera:

* ``nodes[0]``, the capture's world: its ``rotation`` turns the capture's frame to glTF's +Y up (when the
  capture's up is known) and its children are the other two;
* ``nodes[1]``: the mesh, placed by ``rotation`` M = Rᵀ S and ``translation`` T (surface frame → world);
* ``nodes[2]``: ``cameras[0]``, the capture's camera. Its node's rotation is M too, because glTF cameras look
  down their local −z with +y up, which is the surface frame; its translation is the camera centre C. glTF's
  perspective camera has no principal point, so ``extras`` keep the exact ``K``, ``width``, ``height`` and the
  quad's ``depth`` D (with ``depthSource``); Strata reads the camera from there and checks the two nodes
  against it.

Files written before the placement have one node holding the mesh (and perhaps the +Y-up rotation); their
plane is inferred (:func:`strata.model.image_plane.legacy_image_plane`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera
from strata.core.json_node import JsonNode
from strata.model.image_plane import SURFACE_FROM_CAMERA, ImagePlane

# How far (relative to the scene's size, or in a rotation's entries) a node may sit from the recorded camera's
# placement: float32-free JSON numbers, so only a hand-edited file strays this far.
PLACEMENT_TOLERANCE = 1e-6
# Coordinates, depths and K's entries beyond this are refused: no capture is that large, and squares of such
# numbers overflow float64 in the renderers.
COORDINATE_LIMIT = 1e9


def quaternion(rotation: np.ndarray) -> list[float]:
    """A rotation matrix as glTF's unit quaternion (x, y, z, w), w ≥ 0."""
    q = Rotation.from_matrix(np.asarray(rotation, np.float64)).as_quat()
    return [float(v) for v in (q if q[3] >= 0 else -q)]


def node_rotation(node: JsonNode) -> np.ndarray:
    """The rotation (3, 3) of a node's ``rotation`` (a unit quaternion x, y, z, w); identity when absent."""
    if not node.has("rotation"):
        return np.eye(3)
    field = node.member("rotation")
    q = np.array([v.number(-1.0, 1.0) for v in field.items(length=4)])
    if abs(np.linalg.norm(q) - 1) > 1e-3:
        raise field.error(f"expected a unit quaternion, got length {np.linalg.norm(q):.6g}")
    return Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()


def _node_translation(node: JsonNode) -> np.ndarray:
    if not node.has("translation"):
        return np.zeros(3)
    return np.array([v.number(-COORDINATE_LIMIT, COORDINATE_LIMIT) for v in node.member("translation").items(length=3)])


def image_plane_gltf(plane: ImagePlane, root: dict) -> tuple[list[dict], list[dict]]:
    """(nodes, cameras) for a model whose mesh is ``meshes[0]``: ``root`` (the capture world's node: name,
    rotation, extras) gets the mesh's and the camera's nodes as children."""
    c = plane.camera
    rotation = quaternion(plane.rotation)
    fy = c.K[1, 1]
    perspective = {"yfov": 2 * math.atan(c.height / (2 * fy)), "aspectRatio": (c.width / c.K[0, 0]) / (c.height / fy),
                   "znear": plane.depth / 100, "zfar": plane.depth * 100}
    nodes = [{**root, "children": [1, 2]},
             {"mesh": 0, "name": "image plane (relightable dynamic texture)", "rotation": rotation,
              "translation": [float(v) for v in plane.translation]},
             {"camera": 0, "name": f"capture camera{' ' + c.name if c.name else ''}", "rotation": rotation,
              "translation": [float(v) for v in c.centre],
              "extras": {"K": c.K.tolist(), "width": c.width, "height": c.height, "depth": plane.depth,
                         "depthSource": plane.depth_source}}]
    return nodes, [{"type": "perspective", "perspective": perspective}]


def read_image_plane(nodes: list[JsonNode]) -> ImagePlane | None:
    """The recorded plane of a model file's ``nodes``, or None for a one-node file (written before it)."""
    root = nodes[0]
    if not root.has("children"):
        return None
    children = root.member("children").items(length=2)
    mesh_node, camera_node = (nodes[child.index(len(nodes), "nodes")] for child in children)
    mesh_node.member("mesh").integer(0, 0)
    camera_node.member("camera").integer(0, 0)
    extras = camera_node.member("extras")
    K = np.array([[v.number(-COORDINATE_LIMIT, COORDINATE_LIMIT) for v in row.items(length=3)]
                  for row in extras.member("K").items(length=3)])
    width = extras.member("width").integer(1, 1 << 16)
    height = extras.member("height").integer(1, 1 << 16)
    depth = extras.member("depth").number(0.0, COORDINATE_LIMIT)
    if not depth > 0:
        raise extras.member("depth").error("the quad's depth must be positive")
    source = extras.member("depthSource").string(("capture", "default"))
    rotation = node_rotation(camera_node) @ SURFACE_FROM_CAMERA.T  # Rᵀ = M Sᵀ
    R = rotation.T
    centre = _node_translation(camera_node)
    camera = Camera(K, R, -R @ centre, width, height, "capture").validated(str(camera_node.source))
    plane = ImagePlane(camera, depth, source)
    scale = max(float(np.linalg.norm(centre)), depth, 1.0)
    if (np.abs(node_rotation(mesh_node) - plane.rotation).max() > 1e-5
            or np.abs(_node_translation(mesh_node) - plane.translation).max() > PLACEMENT_TOLERANCE * scale):
        raise mesh_node.error("the mesh node's placement disagrees with the capture camera's (nodes[2]): "
                              "the image plane must stand at the camera's recorded depth")
    return plane
