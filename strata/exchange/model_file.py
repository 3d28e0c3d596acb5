"""Strata model files: one glTF 2.0 binary (.glb) per model, written and read here (format: docs/model_file.md).

* :func:`write_model_glb` / :func:`read_model_glb`: a dynamic-textured model. The mesh (positions in the
  model's frame, texture coordinates, normals when the mesh has them; for a fixed-camera relighting model one
  quad, the camera's image plane in the surface frame: x right, y up, z toward the viewer), the mean texture as
  the material's ``baseColorTexture`` so any glTF viewer shows it, and ``materials[0].extensions.
  STRATA_dynamic_texture`` (:mod:`strata.exchange.dynamic_texture_ext`). A captured model's node carries the
  rotation from the capture's frame to glTF's +Y up (``rotation``, with the capture's up in ``extras``), so
  viewers show it standing; the mesh and the texture's directions stay in the capture's frame, and
  :func:`read_model_glb` reads them there (the node's rotation un-applied), so the capture's own cameras still
  see the model as the photos did. :func:`read_model_rotation` gives the rotation (identity for files
  without one). A relightable model's quad is placed in its capture's world, with the capture's camera
  beside it (:mod:`strata.exchange.capture_camera`); :func:`read_any_glb` returns that
  :class:`~strata.model.image_plane.ImagePlane` (inferred for files written before it). Optionally the
  material is ``KHR_materials_unlit``, so viewers draw the mean texture with the photos' shading as it is instead
  of lighting it again.
* :func:`write_displaced_glb` / :func:`read_displaced_glb`: a displacement-mapped model (thesis §5). The base
  mesh with ``NORMAL`` (the displacement directions) and ``TANGENT``, ``materials[0].extensions.
  STRATA_displacement`` (:mod:`strata.exchange.displacement_ext`) and the tangent-space normal map as the
  material's ``normalTexture``; optionally a dynamic texture over the same mesh beside it.

The container (chunks, buffer views, accessors, PNG images, the mesh primitive) is
:mod:`strata.exchange.gltf_container`. Readers check every field before use: a file gives a valid model or an
:class:`~strata.core.errors.InputError` naming the file and the JSON path of the bad field.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from strata.core.errors import InputError
from strata.exchange.capture_camera import image_plane_gltf, node_rotation, quaternion, read_image_plane
from strata.exchange.displacement_ext import DISPLACEMENT, build_displacement, read_displacement
from strata.exchange.dynamic_texture_ext import EXTENSION, build_dynamic_texture, read_dynamic_texture
from strata.exchange.gltf_container import GlbBuilder, GlbFile, mesh_primitive, read_glb, write_glb
from strata.model.displacement_bake import DisplacementMap, vertex_tangents
from strata.model.dynamic_model import DynamicModel
from strata.model.image_plane import ImagePlane, legacy_image_plane
from strata.model.orientation import Orientation

__all__ = ["DISPLACEMENT", "EXTENSION", "UNLIT", "StoredModel", "read_any_glb", "read_displaced_glb", "read_model_glb",
           "read_model_rotation", "write_displaced_glb", "write_model_glb"]

# glTF's own extension for materials drawn without lighting: a captured texture holds the photos' shading already
UNLIT = "KHR_materials_unlit"

SAMPLERS = [{"magFilter": 9729, "minFilter": 9729}]  # LINEAR


def scene_nodes(name: str, orientation: Orientation | None, plane: ImagePlane | None) -> dict:
    """The glTF ``nodes`` (and ``cameras``) of a one-mesh model: one node holding ``meshes[0]``, turned to +Y up
    by ``orientation``; or, with ``plane`` (a fixed-camera model's), the capture's world with the placed mesh
    and the capture's camera below it (:mod:`strata.exchange.capture_camera`)."""
    node = {"mesh": 0, "name": name}
    if orientation is not None and orientation.up is not None:
        node["rotation"] = quaternion(orientation.rotation)
        node["extras"] = {"captureUp": [float(v) for v in orientation.up],
                          "frame": "rotation: the capture's frame (POSITION, NORMAL, the dynamic texture's "
                                   "directions) to +Y up"}
    if plane is None:
        return {"nodes": [node]}
    del node["mesh"]
    node["name"] = "capture world"
    node.setdefault("extras", {})["frame"] = ("rotation: the capture's world to +Y up; the mesh's node places "
                                              "the quad (the surface frame of the texture's light directions)")
    nodes, cameras = image_plane_gltf(plane, node)
    return {"nodes": nodes, "cameras": cameras}


def _unlit(gltf: dict, unlit: bool) -> dict:
    """``gltf`` with its material marked ``KHR_materials_unlit`` when ``unlit``."""
    if unlit:
        gltf["materials"][0].setdefault("extensions", {})[UNLIT] = {}
        gltf["extensionsUsed"].append(UNLIT)
    return gltf


def write_model_glb(path: str | os.PathLike, model: DynamicModel, orientation: Orientation | None = None,
                    plane: ImagePlane | None = None, unlit: bool = False) -> Path:
    """Write ``model`` as a .glb (atomically); with ``orientation`` (a capture's up), its root node turns the
    capture's frame to glTF's +Y up; with ``plane`` (a relightable model's), the mesh stands in the capture's
    world and the capture's camera is written beside it; with ``unlit``, the material is ``KHR_materials_unlit``
    (viewers draw the base colour as it is, unshaded)."""
    if plane is not None and model.parameter != "light":
        raise ValueError("only a relightable (fixed-camera) model has an image plane")
    b = GlbBuilder()
    primitive = mesh_primitive(b, model.mesh)
    base, extension = build_dynamic_texture(b, model)
    gltf = {
        "asset": {"version": "2.0", "generator": "strata"},
        "extensionsUsed": [EXTENSION],
        "scene": 0, "scenes": [{"nodes": [0]}], **scene_nodes(f"dynamic texture ({model.parameter})", orientation,
                                                              plane),
        "meshes": [{"primitives": [primitive]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0,
                                                "roughnessFactor": 1.0},
                       "extensions": {EXTENSION: extension}}],
        "textures": [{"source": base, "sampler": 0}], "samplers": SAMPLERS,
    }
    return write_glb(Path(path), _unlit(gltf, unlit), b)


def read_model_glb(path: str | os.PathLike) -> DynamicModel:
    """The (stored) dynamic-textured model of a .glb written by :func:`write_model_glb`, in its mesh's own frame
    (a captured model's: the capture's, the node's rotation un-applied), or InputError."""
    return read_dynamic_texture(read_glb(path))


def read_model_rotation(path: str | os.PathLike) -> np.ndarray:
    """The rotation (3, 3) a model's root node applies, mesh frame → glTF +Y up (:func:`root_rotation`)."""
    return root_rotation(read_glb(path))


def root_rotation(glb: GlbFile) -> np.ndarray:
    """The rotation (3, 3) of ``nodes[0].rotation``, a unit quaternion (x, y, z, w); the identity when the node
    has none (files from before it was written)."""
    return node_rotation(glb.root.member("nodes").items(min_length=1)[0])


def write_displaced_glb(path: str | os.PathLike, dmap: DisplacementMap, appearance: DynamicModel | None = None,
                        orientation: Orientation | None = None, plane: ImagePlane | None = None,
                        unlit: bool = False) -> Path:
    """Write the base mesh (with ``NORMAL`` and ``TANGENT``), its displacement map and normal maps, and
    optionally a dynamic texture over the same mesh, as one .glb (atomically); ``orientation``, ``plane`` (a
    relief over a fixed-camera model's quad) and ``unlit`` as for :func:`write_model_glb`."""
    mesh = dmap.base
    if appearance is not None and (appearance.mesh.faces.shape != mesh.faces.shape or appearance.mesh.uvs is None
                                   or appearance.mesh.uvs.shape != mesh.uvs.shape
                                   or not np.allclose(appearance.mesh.uvs, mesh.uvs, atol=1e-6)):
        raise InputError("appearance", "mesh", "the dynamic texture's mesh is not the displacement's base mesh "
                         "(its faces or texture coordinates differ)")
    b = GlbBuilder()
    primitive = mesh_primitive(b, mesh, vertex_tangents(mesh))
    extensions, used, textures = {}, [DISPLACEMENT], []
    material = {"pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0}}
    if appearance is not None:
        base_image, extensions[EXTENSION] = build_dynamic_texture(b, appearance)
        textures.append({"source": base_image, "sampler": 0})
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": len(textures) - 1}
        used.insert(0, EXTENSION)
    extensions[DISPLACEMENT], normal_image = build_displacement(b, dmap)
    textures.append({"source": normal_image, "sampler": 0})
    material["normalTexture"] = {"index": len(textures) - 1}
    material["extensions"] = extensions
    gltf = {
        "asset": {"version": "2.0", "generator": "strata"}, "extensionsUsed": used,
        "scene": 0, "scenes": [{"nodes": [0]}], **scene_nodes("displacement-mapped base mesh", orientation, plane),
        "meshes": [{"primitives": [primitive]}], "materials": [material],
        "textures": textures, "samplers": SAMPLERS,
    }
    return write_glb(Path(path), _unlit(gltf, unlit), b)


def read_displaced_glb(path: str | os.PathLike) -> DisplacementMap:
    """The displacement map of a .glb written by :func:`write_displaced_glb`, or InputError."""
    return read_displacement(read_glb(path))


class StoredModel(NamedTuple):
    """What a Strata .glb holds: the ``model``, its root node's ``rotation`` (mesh or capture frame → +Y up),
    and for a relightable model its ``plane`` (recorded, or inferred for older files; None otherwise)."""

    model: DynamicModel | DisplacementMap
    rotation: np.ndarray
    plane: ImagePlane | None
    appearance: DynamicModel | None = None  # a displaced model's dynamic texture over its base (three tiers)


def read_any_glb(path: str | os.PathLike) -> StoredModel:
    """The model of any Strata .glb — its displacement map when its material carries ``STRATA_displacement``
    (with the dynamic texture beside it, if any, as ``appearance``), else its dynamic texture — with its
    :func:`root_rotation` and image plane, from one read of the file; InputError naming the bad field."""
    glb = read_glb(path)
    materials = glb.root.object().get("materials")
    first = materials[0] if isinstance(materials, list) and materials else None
    extensions = first.get("extensions") if isinstance(first, dict) else None
    nodes = glb.root.member("nodes").items(min_length=1)
    if isinstance(extensions, dict) and DISPLACEMENT in extensions:
        appearance = read_dynamic_texture(glb) if EXTENSION in extensions else None
        return StoredModel(read_displacement(glb), root_rotation(glb), read_image_plane(nodes), appearance)
    model = read_dynamic_texture(glb)
    plane = read_image_plane(nodes)
    if plane is None and model.parameter == "light":
        plane = legacy_image_plane(model.texture.size)
    elif plane is not None and model.parameter != "light":
        raise glb.error("nodes[0].children", "only a relightable model is placed by a capture camera")
    return StoredModel(model, root_rotation(glb), plane)
