"""Geometry of the virtual test rigs as triangle meshes, written as ASCII STL (metres).

Builders return a ``meshio.Mesh``; writing is a separate step (``write_stl``), because
LIGGGHTS reads only ASCII STL (a binary file reads as an empty mesh).
"""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import dataclass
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


# --------------------------------------------------------------------------- vibratory hopper
HOPPER_PARTS = ("floor", "wall", "track", "chute")


def merge_meshes(parts: dict[str, meshio.Mesh] | list[meshio.Mesh]) -> meshio.Mesh:
    """One triangle mesh of several (points concatenated, no vertex merging)."""
    meshes = list(parts.values()) if isinstance(parts, dict) else list(parts)
    points, triangles, offset = [], [], 0
    for mesh in meshes:
        points.append(np.asarray(mesh.points, dtype=float))
        triangles.append(np.asarray(mesh.cells_dict["triangle"]) + offset)
        offset += len(mesh.points)
    return meshio.Mesh(np.vstack(points), [("triangle", np.vstack(triangles))])


def triangle_normals(mesh: meshio.Mesh) -> np.ndarray:
    """Unit normals of the mesh's triangles, by their winding (right-hand rule)."""
    p = np.asarray(mesh.points)[mesh.cells_dict["triangle"]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.linalg.norm(n, axis=1)[:, None]


def boundary_edges(mesh: meshio.Mesh, decimals: int = 9) -> list[tuple[tuple, tuple]]:
    """Edges used by one triangle only (an open rim), vertices compared by position."""
    pts = np.round(np.asarray(mesh.points), decimals)
    count: dict[tuple, int] = {}
    for tri in mesh.cells_dict["triangle"]:
        for a, b in ((0, 1), (1, 2), (2, 0)):
            edge = tuple(sorted((tuple(pts[tri[a]]), tuple(pts[tri[b]]))))
            count[edge] = count.get(edge, 0) + 1
    return [edge for edge, n in count.items() if n == 1]


def _quads(grid: np.ndarray, columns_closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Points and triangles of a structured (rows x columns x 3) grid of vertices, each
    triangle wound so that its normal points up (+z)."""
    rows, cols = grid.shape[:2]
    points = grid.reshape(-1, 3)
    n_cols = cols if columns_closed else cols - 1
    triangles = []
    for i in range(rows - 1):
        for j in range(n_cols):
            a, b = i * cols + j, i * cols + (j + 1) % cols
            c, d = (i + 1) * cols + (j + 1) % cols, (i + 1) * cols + j
            triangles += [(a, b, c), (a, c, d)]
    triangles = np.array(triangles, dtype=int).reshape(-1, 3)
    p = points[triangles]
    up = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]
    triangles[up < 0] = triangles[up < 0][:, ::-1]
    return points, triangles


@dataclass(frozen=True)
class HopperShape:
    """The vibratory hopper's bowl, derived from its design values (metres, degrees).

    A vertical cylindrical wall of ``diameter_m`` and ``height_m`` on a conical bottom that
    falls from the axis to the wall at ``bottom_inclination_deg``; a spiral track of
    ``track_width_m`` on the wall rising ``track_pitch_m`` per turn (anticlockwise seen from
    above, i.e. right-handed about +z) from the floor at azimuth 0 up to ``track_top_m``;
    from its end a straight chute leaves the bowl tangentially, falling at
    ``chute_slope_deg``, through a notch in the wall, until its inner edge is
    ``chute_reach_m`` outside the wall, between two side rails of ``rail_height_m``. The
    outlet (counting) surface is a vertical cylinder ``outlet_clearance_m`` outside the
    wall: a clump has left the bowl once it is wholly outside it.
    ``n_around`` faces per turn (wall, floor and track share the azimuths; the wall's
    faces lie at its radius, the track's outer edge on them).
    """

    diameter_m: float
    height_m: float
    bottom_inclination_deg: float
    track_pitch_m: float
    track_width_m: float
    track_top_m: float
    chute_slope_deg: float = 5.0
    chute_reach_m: float = 0.05
    rail_height_m: float = 0.03
    outlet_clearance_m: float = 0.01
    n_around: int = 36
    max_aspect: float = 4.0

    def __post_init__(self):
        if min(self.diameter_m, self.height_m, self.track_pitch_m, self.track_width_m) <= 0:
            raise ValueError("a hopper needs a positive diameter, height, pitch and track width")
        if self.track_width_m >= self.radius_m * 0.8:
            raise ValueError("the track is wider than 80 % of the bowl's radius")
        if not 0 <= self.bottom_inclination_deg < 45:
            raise ValueError("the bottom inclination must lie in [0, 45) degrees")
        if not 0 <= self.chute_slope_deg < 60:
            raise ValueError("the chute slope must lie in [0, 60) degrees")
        if not 0 < self.outlet_clearance_m < self.chute_reach_m:
            raise ValueError("the outlet surface must lie between the wall and the chute's end")
        if self.n_around < 8:
            raise ValueError("a hopper needs at least 8 faces per turn")
        if not self.track_pitch_m / self.n_around < self.track_top_m < self.height_m:
            raise ValueError("the track's top must lie between one segment's rise and the rim")

    @property
    def radius_m(self) -> float:
        return self.diameter_m / 2.0

    @property
    def step_rad(self) -> float:
        return 2.0 * np.pi / self.n_around

    @property
    def segments(self) -> int:
        """Track segments: the track's top rounded to the nearest whole segment."""
        turns = self.track_top_m / self.track_pitch_m
        return max(1, int(round(turns * self.n_around)))

    @property
    def end_rad(self) -> float:
        """Azimuth of the track's end (the chute's start)."""
        return self.segments * self.step_rad

    @property
    def top_m(self) -> float:
        """Height of the track's end as built (``track_top_m`` to the nearest segment)."""
        return self.track_pitch_m * self.segments / self.n_around

    @property
    def turns(self) -> float:
        return self.segments / self.n_around

    @property
    def inner_radius_m(self) -> float:
        """The track's inner edge (face centres), the radius of the track-free middle."""
        return self.radius_m - self.track_width_m

    @property
    def apex_m(self) -> float:
        """Height of the conical bottom on the axis (the wall's foot is at z = 0)."""
        return self._vertex_radius(self.radius_m) * np.tan(np.radians(self.bottom_inclination_deg))

    def _vertex_radius(self, face_radius: float) -> float:
        return face_radius / np.cos(self.step_rad / 2.0)

    def floor_height(self, r_m):
        """Height of the conical bottom at distance ``r_m`` from the axis."""
        rv = self._vertex_radius(self.radius_m)
        return (rv - np.asarray(r_m)) * np.tan(np.radians(self.bottom_inclination_deg))

    def track_height(self, azimuth_rad):
        """Height of the track at an azimuth (radians from its start, unwrapped)."""
        return self.track_pitch_m * np.asarray(azimuth_rad) / (2.0 * np.pi)

    # the chute: a straight strip from the track's end edge, leaving tangentially
    def _chute_frame(self):
        e = self.end_rad
        radial = np.array([np.cos(e), np.sin(e), 0.0])
        along = np.array([-np.sin(e), np.cos(e), -np.tan(np.radians(self.chute_slope_deg))])
        return radial, along

    @property
    def chute_length_m(self) -> float:
        """Horizontal length of the chute: until its inner edge is ``chute_reach_m`` out."""
        r_in = self._vertex_radius(self.inner_radius_m)
        return float(np.sqrt((self.radius_m + self.chute_reach_m) ** 2 - r_in**2))

    def chute_point(self, s_m: float, r_m: float) -> np.ndarray:
        """The chute's surface ``s_m`` along it (horizontally) at lateral radius ``r_m``."""
        radial, along = self._chute_frame()
        return radial * r_m + np.array([0.0, 0.0, self.top_m]) + along * s_m

    @property
    def notch(self) -> tuple[float, float, float]:
        """(start, end, wall top) of the wall's notch the chute passes: azimuths in
        radians, the lowered wall's top in metres (just under the chute)."""
        r_in = self._vertex_radius(self.inner_radius_m)
        s_cross = float(np.sqrt(self.radius_m**2 - r_in**2)) if r_in < self.radius_m else 0.0
        span = np.arctan2(s_cross, r_in)
        top = self.top_m - s_cross * np.tan(np.radians(self.chute_slope_deg)) - 0.002
        return self.end_rad, self.end_rad + span, top

    def floor(self) -> meshio.Mesh:
        """The conical bottom: a fan around the apex and rings out to the wall's foot,
        normals up."""
        rv = self._vertex_radius(self.radius_m)
        width = 2.0 * rv * np.sin(self.step_rad / 2.0)
        rings = max(1, int(np.ceil(rv / (self.max_aspect * width))))
        angles = np.arange(self.n_around) * self.step_rad
        radii = np.linspace(0.0, rv, rings + 1)[1:]
        grid = np.array(
            [[(r * np.cos(a), r * np.sin(a), self.floor_height(r)) for a in angles] for r in radii]
        )
        points, triangles = _quads(grid, columns_closed=True)
        apex = len(points)
        fan = [(apex, j, (j + 1) % self.n_around) for j in range(self.n_around)]
        points = np.vstack([points, [(0.0, 0.0, self.apex_m)]])
        return meshio.Mesh(points, [("triangle", np.vstack([fan, triangles]))])

    def wall(self) -> meshio.Mesh:
        """The vertical wall, normals toward the axis; over the notch only up to the
        chute. Its faces lie at ``radius_m`` (the vertices just outside)."""
        rv = self._vertex_radius(self.radius_m)
        width = 2.0 * rv * np.sin(self.step_rad / 2.0)
        start, end, notch_top = self.notch
        # one set of ring levels for every column, so that neighbouring columns share
        # their vertical edges (a notch column stops at the notch's top)
        rings = max(1, int(np.ceil(self.height_m / (self.max_aspect * width))))
        levels = np.linspace(0.0, self.height_m, rings + 1)
        notch_levels = np.append(levels[levels < notch_top - 1e-9], notch_top)
        points, triangles = [], []
        for j in range(self.n_around):
            a0, a1 = j * self.step_rad, (j + 1) * self.step_rad
            # the notch's columns: from the track's end (a column boundary) over its span
            offset = (a0 - start) % (2.0 * np.pi)
            in_notch = offset < (end - start) - 1e-9 or offset > 2.0 * np.pi - 1e-9
            column = notch_levels if in_notch else levels
            for z0, z1 in zip(column[:-1], column[1:], strict=True):
                base = len(points)
                points += [
                    (rv * np.cos(a0), rv * np.sin(a0), z0),
                    (rv * np.cos(a1), rv * np.sin(a1), z0),
                    (rv * np.cos(a1), rv * np.sin(a1), z1),
                    (rv * np.cos(a0), rv * np.sin(a0), z1),
                ]
                # anticlockwise from above: (0, 2, 1) winds with the normal toward the axis
                triangles += [(base, base + 2, base + 1), (base, base + 3, base + 2)]
        return meshio.Mesh(np.array(points), [("triangle", np.array(triangles))])

    def track(self) -> meshio.Mesh:
        """The spiral track: a strip from the wall to ``track_width_m`` inside it, one quad
        per azimuth step, rising from the floor (at the wall's foot, a smooth entry) to
        ``top_m``; normals up."""
        rv = self._vertex_radius(self.radius_m)
        r_in = self._vertex_radius(self.inner_radius_m)
        angles = np.arange(self.segments + 1) * self.step_rad
        z = self.track_height(angles)
        grid = np.array(
            [
                [(r * np.cos(a), r * np.sin(a), h) for a, h in zip(angles, z, strict=True)]
                for r in (r_in, rv)
            ]
        )
        points, triangles = _quads(grid)
        return meshio.Mesh(points, [("triangle", triangles)])

    def chute(self) -> meshio.Mesh:
        """The outlet chute from the track's end edge outward, normals up, with a side rail
        of ``rail_height_m`` along each edge (a U channel: clumps leave over its end only)."""
        rv = self._vertex_radius(self.radius_m)
        r_in = self._vertex_radius(self.inner_radius_m)
        n = max(1, int(np.ceil(self.chute_length_m / (self.max_aspect * self.track_width_m))))
        s = np.linspace(0.0, self.chute_length_m, n + 1)
        grid = np.array([[self.chute_point(si, r) for si in s] for r in (r_in, rv)])
        points, triangles = _quads(grid)
        parts = [meshio.Mesh(points, [("triangle", triangles)])]
        lift = np.array([0.0, 0.0, self.rail_height_m])
        for edge, inward in ((grid[0], 1.0), (grid[1], -1.0)):
            rail = np.array([edge, edge + lift])  # rows: foot, top; columns: along
            pts = rail.reshape(-1, 3)
            cols = len(edge)
            tri = []
            for j in range(cols - 1):
                a, b, c, d = j, j + 1, cols + j + 1, cols + j
                tri += [(a, b, c), (a, c, d)]
            tri = np.array(tri)
            radial, _ = self._chute_frame()
            p = pts[tri]
            normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
            flip = normal @ radial * inward < 0
            tri[flip] = tri[flip][:, ::-1]
            parts.append(meshio.Mesh(pts, [("triangle", tri)]))
        return merge_meshes(parts)

    def parts(self) -> dict[str, meshio.Mesh]:
        """The bowl's four parts (``HOPPER_PARTS``), each its own mesh."""
        return {name: getattr(self, name)() for name in HOPPER_PARTS}

    def bowl(self) -> meshio.Mesh:
        """Floor, wall, track and chute as one mesh (the one the vibration moves)."""
        return merge_meshes(self.parts())

    @property
    def outlet_radius_m(self) -> float:
        """Radius of the outlet surface: ``outlet_clearance_m`` outside the wall's faces."""
        return self.radius_m + self.outlet_clearance_m

    def outlet(self, z_low_m: float, z_high_m: float) -> meshio.Mesh:
        """The outlet (counting) surface: a vertical cylinder ``outlet_clearance_m`` outside
        the wall from ``z_low_m`` to ``z_high_m``, one ring of quads, normals outward. The
        chute passes through it; a clump has left the bowl once it is wholly outside."""
        if not z_low_m < z_high_m:
            raise ValueError("the outlet surface needs z_low_m < z_high_m")
        n = self.n_around
        rv = self._vertex_radius(self.outlet_radius_m)
        angles = np.arange(n) * self.step_rad
        ring = np.array([(rv * np.cos(a), rv * np.sin(a)) for a in angles])
        points = np.vstack([np.column_stack([ring, np.full(n, z)]) for z in (z_low_m, z_high_m)])
        triangles = []
        for j in range(n):
            a, b = j, (j + 1) % n
            # anticlockwise from above: (a, b, b + n) winds with the normal away from the axis
            triangles += [(a, b, b + n), (a, b + n, a + n)]
        return meshio.Mesh(points, [("triangle", np.array(triangles))])

    def outlet_sector(self) -> tuple[float, float]:
        """Azimuths (radians, unwrapped from the track's end) where the chute crosses the
        outlet surface: a clump crossing there left by the chute, elsewhere over the rim."""
        r = self.outlet_radius_m
        lo = hi = None
        for lateral in (
            self._vertex_radius(self.inner_radius_m),
            self._vertex_radius(self.radius_m),
        ):
            s = float(np.sqrt(max(r**2 - lateral**2, 0.0)))
            azimuth = self.end_rad + float(np.arctan2(s, lateral))
            lo = azimuth if lo is None else min(lo, azimuth)
            hi = azimuth if hi is None else max(hi, azimuth)
        pad = np.arctan2(self.track_width_m, r)  # a clump's size either side
        return lo - pad, hi + pad


def hopper_bowl(**design) -> meshio.Mesh:
    """The vibratory hopper's bowl as one mesh (see :class:`HopperShape` for the values)."""
    return HopperShape(**design).bowl()
