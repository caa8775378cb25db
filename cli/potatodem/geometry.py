"""Geometry of the virtual test rigs as triangle meshes, written as ASCII STL (metres).

Builders return a ``meshio.Mesh``; writing is a separate step (``write_stl``), because
LIGGGHTS reads only ASCII STL (a binary file reads as an empty mesh).
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import meshio
import numpy as np


def plate(size_x_m: float, size_y_m: float, z_m: float = 0.0) -> meshio.Mesh:
    """A flat rectangular plate centred on the z axis at height ``z_m`` (two triangles)."""
    hx, hy = size_x_m / 2.0, size_y_m / 2.0
    points = np.array([[-hx, -hy, z_m], [hx, -hy, z_m], [hx, hy, z_m], [-hx, hy, z_m]])
    cells = [("triangle", np.array([[0, 1, 2], [0, 2, 3]]))]
    return meshio.Mesh(points, cells)


def stl_text(mesh: meshio.Mesh) -> str:
    """The mesh as ASCII STL text."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mesh.stl"
        meshio.write(path, mesh, file_format="stl", binary=False)
        return path.read_text()


def write_stl(mesh: meshio.Mesh, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(stl_text(mesh))
    return path


def read_stl(text: str) -> meshio.Mesh:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mesh.stl"
        path.write_text(text)
        with warnings.catch_warnings():  # meshio's binary-size probe overflows on ASCII
            warnings.simplefilter("ignore", RuntimeWarning)
            return meshio.read(path, file_format="stl")
