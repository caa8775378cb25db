"""Cut-tuber solids: an ellipsoid intersected with the half-spaces left by knife cuts.

All lengths are in metres. A solid is the set of points ``p`` with
``(x/a)^2 + (y/b)^2 + (z/c)^2 <= 1`` and ``n_k . p <= d_k`` for every cut ``k``; the
plane ``n_k . p = d_k`` is cut face ``k`` (``n_k`` a unit outward normal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Cut:
    """One knife cut: the flesh kept is ``normal . p <= offset_m``."""

    normal: tuple[float, float, float]
    offset_m: float

    def unit_normal(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)


@dataclass(frozen=True)
class CutSolid:
    """Ellipsoid of semi-axes ``semi_axes_m`` centred at the origin, cut by ``cuts``."""

    semi_axes_m: tuple[float, float, float]
    cuts: tuple[Cut, ...] = field(default_factory=tuple)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points (N x 3) inside the solid."""
        a = np.asarray(self.semi_axes_m)
        inside = np.sum((points / a) ** 2, axis=1) <= 1.0
        for cut in self.cuts:
            inside &= points @ cut.unit_normal() <= cut.offset_m
        return inside

    def bounding_box(self, n_probe: int = 200_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of the cut solid, from a dense sample of the ellipsoid."""
        pts = self.sample_interior(n_probe, seed=seed)
        return pts.min(axis=0), pts.max(axis=0)

    def sample_interior(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` points uniformly distributed inside the solid (rejection sampling)."""
        rng = np.random.default_rng(seed)
        a = np.asarray(self.semi_axes_m)
        out: list[np.ndarray] = []
        have = 0
        while have < n:
            batch = rng.uniform(-a, a, size=(max(2 * n, 1000), 3))
            batch = batch[self.contains(batch)]
            out.append(batch)
            have += len(batch)
        return np.concatenate(out)[:n]

    def volume_m3(self, n: int = 400_000, seed: int = 1) -> float:
        """Volume by Monte Carlo over the ellipsoid's box (exact when there are no cuts)."""
        a = np.asarray(self.semi_axes_m)
        if not self.cuts:
            return float(4.0 / 3.0 * np.pi * np.prod(a))
        rng = np.random.default_rng(seed)
        pts = rng.uniform(-a, a, size=(n, 3))
        return float(np.prod(2 * a) * self.contains(pts).mean())

    def skin_tree(self, n_surface: int = 40_000) -> cKDTree:
        """KD-tree over a dense, nearly uniform sample of the ellipsoid surface."""
        # A Fibonacci lattice on the unit sphere, stretched to the ellipsoid; the stretch
        # thins the lattice on the long axis, so the sample is made dense enough that the
        # largest gap stays well under the sphere radii used to fill the solid.
        i = np.arange(n_surface) + 0.5
        polar = np.arccos(1 - 2 * i / n_surface)
        azimuth = np.pi * (1 + 5**0.5) * i
        unit = np.column_stack(
            [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
        )
        return cKDTree(unit * np.asarray(self.semi_axes_m))

    def clearance_m(self, points: np.ndarray, tree: cKDTree | None = None) -> np.ndarray:
        """Distance from interior points to the nearest boundary (skin or cut face).

        A lower bound of the true distance (the full ellipsoid surface and the full cut
        planes are used), so a sphere of this radius lies inside the solid.
        """
        tree = tree or self.skin_tree()
        skin, _ = tree.query(points)
        clearance = skin
        for cut in self.cuts:
            clearance = np.minimum(clearance, cut.offset_m - points @ cut.unit_normal())
        return clearance

    def cut_face_distance_m(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest cut plane (inf when there is no cut)."""
        d = np.full(len(points), np.inf)
        for cut in self.cuts:
            d = np.minimum(d, cut.offset_m - points @ cut.unit_normal())
        return d
