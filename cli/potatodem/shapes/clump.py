"""Fill a cut-tuber solid with overlapping spheres (a multisphere clump).

The filling is a greedy set cover: candidate centres on a grid inside the solid each get
the largest radius that keeps the sphere inside (its clearance to skin and cut faces);
at each step the candidate that covers most of the still-uncovered interior sample is
taken. Spheres never poke out of the solid, so the clump is slightly smaller than the
tuber; the volume and inertia errors are reported, not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from potatodem.shapes.solid import CutSolid

SKIN = "skin"
CUT_FACE = "cut"

# LIGGGHTS's fewest Monte Carlo tries for a multisphere template (fewer is an error). The
# decks give each template its mass and inertia (:meth:`Clump.liggghts_template`), so the
# tries only weigh the spheres' volumes for CFD coupling, which no deck here uses; 300 000
# tries cost 0.17 s of every run.
TEMPLATE_TRIES = 1000


@dataclass(frozen=True)
class LiggghtsTemplate:
    """A clump as a deck gives it to ``fix particletemplate/multisphere``.

    ``lines`` are the template file's rows, centred on the clump's centre of mass (with a
    mass and inertia given, LIGGGHTS takes the file's origin as the centre of mass); the
    decks give ``mass_kg`` and ``inertia_kg_m2`` as ``mass M use_density inertia_tensor
    ...``.
    """

    lines: tuple[str, ...]
    mass_kg: float
    inertia_kg_m2: tuple[float, ...]  # Ixx Ixy Ixz Iyy Iyz Izz, as ``inertia_tensor`` takes them


@dataclass(frozen=True)
class Clump:
    """Spheres of a clump in the solid's frame (metres).

    ``faces[i]`` is ``"cut"`` when sphere ``i`` touches a cut plane (it forms a cut face)
    and ``"skin"`` otherwise. ``frame`` is the rotation from the solid's canonical frame to
    the frame of ``centres_m`` (identity for a clump as built; see :meth:`rotated`).
    """

    centres_m: np.ndarray
    radii_m: np.ndarray
    faces: tuple[str, ...]
    solid: CutSolid
    frame: np.ndarray | None = field(default=None, repr=False)

    def rotated(self, rotation: np.ndarray) -> Clump:
        """The same clump turned by the 3 x 3 rotation matrix ``rotation`` about the frame
        origin (the solid's centre): sphere centres and the frame turn, radii and faces stay."""
        rotation = np.asarray(rotation, dtype=float)
        frame = rotation if self.frame is None else rotation @ self.frame
        return replace(self, centres_m=self.centres_m @ rotation.T, frame=frame)

    @property
    def n_spheres(self) -> int:
        return len(self.radii_m)

    @property
    def min_radius_m(self) -> float:
        return float(self.radii_m.min())

    def union_contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points (N x 3) inside at least one sphere."""
        inside = np.zeros(len(points), dtype=bool)
        for centre, radius in zip(self.centres_m, self.radii_m, strict=True):
            inside |= ((points - centre) ** 2).sum(axis=1) <= radius**2
        return inside

    def mass_properties(self, density_kg_m3: float, n: int = 200_000, seed: int = 3) -> dict:
        """Volume, centre of mass and inertia tensor of the sphere union and of the solid.

        Monte Carlo: the union by sampling its spheres, the solid over its ellipsoid's
        box. The answer is a fixed function of the spheres, the solid, the density, ``n``
        and ``seed``: it is kept in the clump cache (``props/``), as floats that read back
        exactly, and computed once. The clump's accuracy against its solid is stated from
        :meth:`box_properties`.
        """
        from potatodem.shapes.build import cached_json

        key = (
            "mass-properties/3",
            self.centres_m.tolist(),
            self.radii_m.tolist(),
            None if self.frame is None else np.asarray(self.frame).tolist(),
            repr(self.solid),
            float(density_kg_m3),
            int(n),
            int(seed),
        )

        def load(stored: dict) -> dict:
            return {
                name: {k: np.asarray(v) if isinstance(v, list) else v for k, v in part.items()}
                for name, part in stored.items()
            }

        return cached_json(
            "props", key, lambda: self._mass_properties(density_kg_m3, n, seed), load=load
        )

    def _mass_properties(self, density_kg_m3: float, n: int, seed: int) -> dict:
        return {
            "clump": self._union_properties(density_kg_m3, n, seed),
            "solid": self.box_properties(density_kg_m3, n, seed, parts=("solid",))["solid"],
        }

    def box_properties(
        self, density_kg_m3: float, n: int, seed: int, parts=("clump", "solid")
    ) -> dict:
        """Volume, centre of mass and inertia of the union and of the solid (``parts``)
        from the same points thrown into the solid's ellipsoid box: the two share their
        sampling error, so their ratio (the clump's accuracy) is sharper than either (not
        cached)."""
        a = np.asarray(self.solid.semi_axes_m)
        lo = (self.centres_m - self.radii_m[:, None]).min(axis=0)
        hi = (self.centres_m + self.radii_m[:, None]).max(axis=0)
        if self.frame is None:
            lo, hi = np.minimum(-a, lo), np.maximum(a, hi)
        else:  # the turned solid hugs its sphere union: a margin of a quarter of its extent
            lo, hi = lo - 0.25 * (hi - lo), hi + 0.25 * (hi - lo)
        rng = np.random.default_rng(seed)
        pts = rng.uniform(lo, hi, size=(n, 3))
        box = float(np.prod(hi - lo))
        masks = {
            "clump": lambda: self.union_contains(pts),
            "solid": lambda: self.solid.contains(pts if self.frame is None else pts @ self.frame),
        }
        out = {}
        for name in parts:
            mask = masks[name]()
            inside = pts[mask]
            volume = box * mask.mean()
            com = inside.mean(axis=0)
            r = inside - com
            mass = density_kg_m3 * volume
            inertia = mass * (np.eye(3) * (r**2).sum(axis=1).mean() - (r.T @ r) / len(r))
            out[name] = {
                "volume_m3": volume,
                "com_m": com,
                "inertia_kg_m2": inertia,
                "mass_kg": mass,
            }
        return out

    def _union_properties(self, density_kg_m3: float, n: int, seed: int) -> dict:
        """Volume, centre of mass and inertia of the sphere union, by sampling each sphere.

        About ``n`` points in all, shared among the spheres by volume, each point weighed by
        one over the number of spheres that hold it: the sum over spheres is then the
        integral over their union, each overlap counted once. Five times less scatter
        than the same number of points thrown into the bounding box (0.1 % in mass, 0.3 %
        in the principal moments at 200 000 points on a 26-sphere clump, between seeds).
        """
        rng = np.random.default_rng([seed, 1])
        centres, radii = self.centres_m, self.radii_m
        volumes = 4.0 / 3.0 * np.pi * radii**3
        counts = np.maximum(256, np.round(n * volumes / volumes.sum())).astype(int)
        if len(radii) == 1:  # a sphere: exact
            mass = density_kg_m3 * float(volumes[0])
            return {
                "volume_m3": float(volumes[0]),
                "com_m": np.array(centres[0], dtype=float),
                "inertia_kg_m2": 0.4 * mass * float(radii[0]) ** 2 * np.eye(3),
                "mass_kg": mass,
            }
        m0, m1, m2 = 0.0, np.zeros(3), np.zeros((3, 3))
        for centre, radius, volume, k in zip(centres, radii, volumes, counts, strict=True):
            u = rng.normal(size=(k // 2, 3))
            u /= np.linalg.norm(u, axis=1)[:, None]
            u *= (radius * rng.random(k // 2) ** (1.0 / 3.0))[:, None]
            u = np.concatenate([u, -u])  # point pairs about the centre: a lone sphere's
            k = len(u)  # centre of mass comes out exact
            x = centre + u
            holders = (((x[:, None, :] - centres[None]) ** 2).sum(axis=2) <= radii**2).sum(axis=1)
            w = volume / k / np.maximum(holders, 1)
            m0 += w.sum()
            m1 += w @ x
            m2 += x.T @ (w[:, None] * x)
        com = m1 / m0
        spread = m2 / m0 - np.outer(com, com)
        mass = density_kg_m3 * m0
        return {
            "volume_m3": float(m0),
            "com_m": com,
            "inertia_kg_m2": mass * (np.trace(spread) * np.eye(3) - spread),
            "mass_kg": float(mass),
        }

    def extent_m(self, direction=(0.0, 0.0, -1.0)) -> float:
        """Extent of the clump along ``direction`` (metres), measured from the frame origin."""
        return float((self.centres_m @ np.asarray(direction) + self.radii_m).max())

    def to_template_lines(self, flesh_type: int | None = None) -> list[str]:
        """Lines of a LIGGGHTS multisphere template file (``x y z r`` in metres).

        With ``flesh_type`` a fifth column carries the atom type of cut-face spheres
        (skin spheres get type 1); LIGGGHTS 3.8.0 reads but does not apply it.
        """
        lines = []
        for c, r, face in zip(self.centres_m, self.radii_m, self.faces, strict=True):
            row = f"{c[0]:.9e} {c[1]:.9e} {c[2]:.9e} {r:.9e}"
            if flesh_type is not None:
                row += f" {flesh_type if face == CUT_FACE else 1}"
            lines.append(row)
        return lines

    def liggghts_template(self, density_kg_m3: float) -> LiggghtsTemplate:
        """The clump's template for a deck: the spheres about its centre of mass, and its
        mass and inertia tensor (about the centre of mass, in the template's axes) from
        :meth:`mass_properties`, the values the tool's own geometry uses. LIGGGHTS's own
        Monte Carlo estimate of them (a fresh one every run) is not made."""
        props = self.mass_properties(1.0)["clump"]  # mass and inertia scale with density
        com = np.asarray(props["com_m"])
        mass = float(density_kg_m3) * float(props["volume_m3"])
        inertia = float(density_kg_m3) * np.asarray(props["inertia_kg_m2"])
        centred = replace(self, centres_m=self.centres_m - com)
        return LiggghtsTemplate(
            lines=tuple(centred.to_template_lines()),
            mass_kg=mass,
            inertia_kg_m2=tuple(
                float(inertia[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
            ),
        )


def fill_with_spheres(
    solid: CutSolid,
    n_spheres: int,
    min_radius_fraction: float = 0.35,
    grid_points: int = 24,
    n_samples: int = 12_000,
    seed: int = 0,
) -> Clump:
    """Cover ``solid`` with ``n_spheres`` overlapping spheres.

    ``min_radius_fraction`` bounds the smallest sphere relative to the largest inscribed
    sphere: small spheres sharpen edges but shorten the Rayleigh time step.
    ``grid_points`` is the candidate grid resolution along the longest axis.
    """
    if n_spheres < 1:
        raise ValueError("a clump needs at least one sphere")
    lo, hi = solid.bounding_box(seed=seed)
    spacing = float((hi - lo).max()) / grid_points
    axes = [np.arange(lo[k] + spacing / 2, hi[k], spacing) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[solid.contains(grid)]
    tree = solid.skin_tree()
    radii = solid.clearance_m(grid, tree)
    r_max = float(radii.max())
    keep = radii >= min_radius_fraction * r_max
    grid, radii = grid[keep], radii[keep]

    samples = solid.sample_interior(n_samples, seed=seed + 1)
    sample_tree = cKDTree(samples)
    rows, cols = [], []
    for i, (c, r) in enumerate(zip(grid, radii, strict=True)):
        hit = sample_tree.query_ball_point(c, r)
        rows.extend([i] * len(hit))
        cols.extend(hit)
    cover = sparse.csr_matrix(
        (np.ones(len(rows), dtype=np.float32), (rows, cols)), shape=(len(grid), len(samples))
    )
    uncovered = np.ones(len(samples), dtype=np.float32)
    chosen: list[int] = []
    for _ in range(n_spheres):
        gain = cover @ uncovered
        gain[chosen] = -1
        best = int(np.argmax(gain))
        if gain[best] <= 0:
            break
        chosen.append(best)
        uncovered[cover[best].indices] = 0.0

    centres, sphere_radii = grid[chosen], radii[chosen]
    # A sphere forms a cut face when it touches a cut plane (within a fraction of the
    # candidate spacing, the resolution of the placement).
    touches_cut = solid.cut_face_distance_m(centres) - sphere_radii <= 0.5 * spacing
    faces = tuple(CUT_FACE if t else SKIN for t in touches_cut)
    return Clump(centres_m=centres, radii_m=sphere_radii, faces=faces, solid=solid)
