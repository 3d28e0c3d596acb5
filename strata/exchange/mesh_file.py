"""Reading and writing triangle meshes (PLY, OBJ, STL, GLB by suffix, through trimesh); writing atomically.

Reading checks what trimesh does not: every face index lies in 0..n-1 (trimesh keeps a negative index, which
numpy would wrap to the last vertex, and an index past the end, which fails later as an ``IndexError``) and
every position is finite, before anything indexes with the faces.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh
from strata.core.outputs import atomic_path

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".off")


def load_trimesh(path: Path, source: str | os.PathLike, field: str) -> trimesh.Trimesh:
    """The triangle mesh file ``path`` as trimesh reads it (unprocessed), with its faces and positions checked;
    a missing file is reported against ``source``'s ``field``, a bad one against the file itself."""
    path = Path(path)
    if not path.is_file():
        raise InputError(source, field, f"{path} not found")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise InputError(path, "mesh", f"unreadable ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") \
            from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(path, "mesh", "holds no triangles")
    TriangleMesh(loaded.vertices, loaded.faces).validated(path)
    return loaded


def texture_coordinates(loaded: trimesh.Trimesh) -> np.ndarray | None:
    """The per-vertex texture coordinates (n, 2) of a mesh trimesh read, with Strata's (glTF's) origin at the
    texture's top-left corner, v growing downward; None when it has none. trimesh's grow upward, as OBJ's and
    PLY's do (its glTF reader flips them so), so v becomes 1 − v."""
    uv = getattr(loaded.visual, "uv", None)
    if uv is None or len(uv) != len(loaded.vertices):
        return None
    uv = np.asarray(uv, dtype=np.float64)
    return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> Path:
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(path, "output", f"unknown mesh format {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    with atomic_path(path) as tmp:
        mesh.export(tmp, file_type=path.suffix.lower().lstrip("."))
    return path
