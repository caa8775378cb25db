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


def plate(size_x_m: float, size_y_m: float, z_m: float = 0.0, centre=(0.0, 0.0)) -> meshio.Mesh:
    """A flat rectangular plate at height ``z_m`` centred on ``centre`` (default: the z
    axis); two triangles."""
    hx, hy = size_x_m / 2.0, size_y_m / 2.0
    cx, cy = centre
    points = np.array(
        [
            [cx - hx, cy - hy, z_m],
            [cx + hx, cy - hy, z_m],
            [cx + hx, cy + hy, z_m],
            [cx - hx, cy + hy, z_m],
        ]
    )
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


def semicircular_guide(
    centreline_radius_m: float,
    inner_diameter_m: float,
    n_along: int = 181,
    n_around: int = 8,
) -> meshio.Mesh:
    """A tube bent along a vertical semicircle in the x–z plane, open at both ends.

    The centreline is a half circle of ``centreline_radius_m`` about the y axis through
    (0, 0, ``centreline_radius_m``): its lowest point is the origin and its ends point up
    at x = ±``centreline_radius_m``. The cross-section is a regular ``n_around``-gon whose
    *inscribed* circle has ``inner_diameter_m``, so every face lies exactly at the inner
    radius, and one face is centred on the outermost line of the bend (where gravity and
    the centripetal force press a sphere). Along the bend there are ``n_along`` segments,
    ``2 n_along n_around`` triangles in all, each a half of a planar trapezoid; normals
    point into the tube. With an odd ``n_along`` a segment (not a ring) sits at the bottom.
    """
    if n_along < 2 or n_around < 3:
        raise ValueError("a guide needs at least 2 segments along and 3 around")
    inner_radius = inner_diameter_m / 2.0
    vertex_radius = inner_radius / np.cos(np.pi / n_around)
    bend = np.linspace(-np.pi / 2.0, np.pi / 2.0, n_along + 1)
    # vertex j sits half a face off the outermost line, so a face is centred on it
    around = (np.arange(n_around) + 0.5) * 2.0 * np.pi / n_around
    outward = np.stack([np.sin(bend), np.zeros_like(bend), -np.cos(bend)], axis=1)
    centre = centreline_radius_m * outward + np.array([0.0, 0.0, centreline_radius_m])
    side = np.array([0.0, 1.0, 0.0])
    points = (
        centre[:, None, :]
        + vertex_radius
        * (
            np.cos(around)[None, :, None] * outward[:, None, :]
            + np.sin(around)[None, :, None] * side[None, None, :]
        )
    ).reshape(-1, 3)

    def index(k, j):
        return k * n_around + j % n_around

    triangles = []
    for k in range(n_along):
        for j in range(n_around):
            a, b = index(k, j), index(k, j + 1)
            c, d = index(k + 1, j + 1), index(k + 1, j)
            triangles += [(a, c, b), (a, d, c)]
    triangles = np.array(triangles)
    # orient every triangle's normal towards the centreline (into the tube)
    p = points[triangles]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    axis_point = centre[np.repeat(np.arange(n_along), 2 * n_around)]
    midpoint = centre[np.repeat(np.arange(1, n_along + 1), 2 * n_around)]
    inward = 0.5 * (axis_point + midpoint) - p.mean(axis=1)
    flip = np.einsum("ij,ij->i", normal, inward) < 0
    triangles[flip] = triangles[flip][:, ::-1]
    return meshio.Mesh(points, [("triangle", triangles)])


def box_walls(size_x_m: float, size_y_m: float, height_m: float, z_m: float = 0.0) -> meshio.Mesh:
    """Four vertical walls around a ``size_x_m`` x ``size_y_m`` rectangle centred on the z
    axis, from ``z_m`` up to ``z_m + height_m``; open at top and bottom (eight triangles,
    normals pointing inward). With :func:`plate` of the same size it is an open box."""
    if min(size_x_m, size_y_m, height_m) <= 0:
        raise ValueError("walls need a positive footprint and height")
    hx, hy = size_x_m / 2.0, size_y_m / 2.0
    z0, z1 = z_m, z_m + height_m
    corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]  # anticlockwise seen from above
    points = np.array([(x, y, z) for z in (z0, z1) for x, y in corners])
    triangles = []
    for k in range(4):
        a, b = k, (k + 1) % 4  # bottom corners of wall k; the top ones are +4
        # anticlockwise corners and this winding give normals toward the z axis
        triangles += [(a, b + 4, b), (a, a + 4, b + 4)]
    return meshio.Mesh(points, [("triangle", np.array(triangles))])


def bottomless_cylinder(
    inner_diameter_m: float,
    height_m: float,
    z_m: float = 0.0,
    n_around: int = 36,
    max_aspect: float = 4.0,
    sweep_deg: float = 360.0,
) -> meshio.Mesh:
    """A vertical tube about the z axis from ``z_m`` to ``z_m + height_m``, open at both ends.

    The cross-section is a regular ``n_around``-gon whose *inscribed* circle has
    ``inner_diameter_m`` (every face lies at the inner radius); along the height the wall
    is cut into rings so that no quad is more than ``max_aspect`` times taller than wide.
    Each quad is two triangles, normals pointing into the tube: ``2 n_around n_rings``
    triangles (a 300 x 550 mm tube with the defaults: 36 x 6 rings, 432 triangles).
    ``sweep_deg`` below 360 keeps only the faces from azimuth 0 to ``sweep_deg`` (90: the
    quarter tube between the +x and +y half-planes), with the same face width.
    """
    if min(inner_diameter_m, height_m) <= 0:
        raise ValueError("a cylinder needs a positive diameter and height")
    if n_around < 3:
        raise ValueError("a cylinder needs at least 3 faces around")
    if not 0 < sweep_deg <= 360:
        raise ValueError("a cylinder's sweep must lie in (0, 360] degrees")
    closed = sweep_deg == 360
    n_faces = n_around if closed else max(1, int(round(n_around * sweep_deg / 360.0)))
    step = np.radians(sweep_deg) / n_faces
    vertex_radius = inner_diameter_m / 2.0 / np.cos(step / 2.0)
    side = 2.0 * vertex_radius * np.sin(step / 2.0)
    n_rings = max(1, int(np.ceil(height_m / (max_aspect * side))))
    n_columns = n_faces if closed else n_faces + 1
    angles = np.arange(n_columns) * step
    levels = z_m + np.linspace(0.0, height_m, n_rings + 1)
    points = np.array(
        [(vertex_radius * np.cos(a), vertex_radius * np.sin(a), z) for z in levels for a in angles]
    )

    def index(k, j):
        return k * n_columns + j % n_columns

    triangles = []
    for k in range(n_rings):
        for j in range(n_faces):
            a, b = index(k, j), index(k, j + 1)
            c, d = index(k + 1, j + 1), index(k + 1, j)
            # anticlockwise seen from above: (a, c, b) winds with the normal toward the axis
            triangles += [(a, c, b), (a, d, c)]
    return meshio.Mesh(points, [("triangle", np.array(triangles))])
