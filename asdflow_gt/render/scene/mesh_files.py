"""Mesh files of ``mesh`` shapes (any format trimesh reads), read once per file version.

A scene's ``mesh`` shape names a file; :func:`read_mesh` reads its triangles (in the item's own
frame, as stored) and caches them by path, size and modification time, so an edited file is read
again and an unchanged one never twice. Reading a scene file reads its meshes
(:func:`.files.load_scene`), so a missing or broken mesh is reported with the scene file's key
before anything renders.
"""
from __future__ import annotations

import os
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ...errors import InputError

__all__ = ["MeshTriangles", "read_mesh"]


class MeshTriangles(NamedTuple):
    """A mesh file's triangles: ``vertices`` (N, 3) float64 and ``faces`` (M, 3) int64."""
    vertices: np.ndarray
    faces: np.ndarray


def read_mesh(path) -> MeshTriangles:
    """The triangles of the mesh file ``path``. :class:`InputError` naming the file where it cannot
    be read or holds no triangle."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError:
        stamp = None                      # reading it says what is wrong
    return _read_mesh(path, stamp)


@lru_cache(maxsize=64)
def _read_mesh(path: str, stamp) -> MeshTriangles:
    import trimesh                        # here: the package's __init__ is slow and only mesh files need it
    try:
        m = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:      # trimesh raises many kinds for unreadable files
        raise InputError(f"cannot read mesh ({exc})", path) from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise InputError("mesh has no triangles", path)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    v.setflags(write=False)
    f.setflags(write=False)
    return MeshTriangles(v, f)
