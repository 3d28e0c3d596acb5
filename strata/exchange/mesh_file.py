"""Writing triangle meshes (PLY, OBJ, STL, GLB by suffix, through trimesh), atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from strata.core.errors import InputError, atomic_path

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".off")


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> Path:
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(path, "output", f"unknown mesh format {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    with atomic_path(path) as tmp:
        mesh.export(tmp, file_type=path.suffix.lower().lstrip("."))
    return path
