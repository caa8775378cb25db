"""Angle of repose from a pile: the same code for simulated piles and recorded profiles.

A pile's free surface is taken, per azimuthal sector, as the top of the highest particle
in each radial bin; a straight line is fitted to the flank of that profile (excluding
the top and the toe, by height: between ``flank`` fractions of the pile's height above
its base), and the angle is atan of the line's slope. The pile's angle is the mean over
sectors with a Student-t confidence interval. A recorded profile (radius vs height, one
per camera view) goes through the same flank rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from potatodem.errors import PotatodemError

FLANK = (0.2, 0.8)  # fractions of the pile height bounding the flank fit


@dataclass(frozen=True)
class FlankFit:
    angle_deg: float
    slope: float
    intercept_m: float
    n_points: int
    r2: float


def flank_angle(radius_m, surface_m, base_m: float = 0.0, flank=FLANK) -> FlankFit:
    """Angle of one profile: line fit of surface height vs radius over the flank.

    ``radius_m`` and ``surface_m`` are the profile's points (any order); the flank is where
    the surface is between ``flank[0]`` and ``flank[1]`` of the profile's height above
    ``base_m``. Raises when fewer than three points lie on the flank.
    """
    r = np.asarray(radius_m, dtype=float)
    z = np.asarray(surface_m, dtype=float) - base_m
    height = float(np.nanmax(z))
    if not height > 0:
        raise PotatodemError("the profile has no height above its base")
    on_flank = (z >= flank[0] * height) & (z <= flank[1] * height)
    if on_flank.sum() < 3:
        raise PotatodemError(
            f"only {int(on_flank.sum())} profile points lie on the flank "
            f"({flank[0]:.0%}–{flank[1]:.0%} of the pile height): the profile is too coarse"
        )
    fit = stats.linregress(r[on_flank], z[on_flank])
    return FlankFit(
        angle_deg=math.degrees(math.atan(-fit.slope)),
        slope=float(fit.slope),
        intercept_m=float(fit.intercept) + base_m,
        n_points=int(on_flank.sum()),
        r2=float(fit.rvalue**2),
    )


def sector_profiles(
    x, y, top, centre=(0.0, 0.0), n_sectors: int = 8, bin_width_m: float = 0.01
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per azimuthal sector, (bin centre radius, highest top) of the occupied radial bins.

    ``top`` is each particle's highest point (z + radius for spheres).
    """
    dx, dy = np.asarray(x) - centre[0], np.asarray(y) - centre[1]
    r = np.hypot(dx, dy)
    sector = ((np.arctan2(dy, dx) + math.pi) / (2 * math.pi) * n_sectors).astype(int)
    sector = np.clip(sector, 0, n_sectors - 1)
    bins = (r / bin_width_m).astype(int)
    top = np.asarray(top, dtype=float)
    profiles = []
    for k in range(n_sectors):
        mine = sector == k
        if not mine.any():
            profiles.append((np.array([]), np.array([])))
            continue
        occupied = np.unique(bins[mine])
        heights = np.array([top[mine & (bins == b)].max() for b in occupied])
        profiles.append(((occupied + 0.5) * bin_width_m, heights))
    return profiles


def pile_angle(
    x,
    y,
    top,
    base_m: float = 0.0,
    centre=(0.0, 0.0),
    n_sectors: int = 8,
    bin_width_m: float = 0.01,
    flank=FLANK,
    confidence: float = 0.95,
) -> dict:
    """Angle of repose of a pile of particles: per-sector flank fits, mean and interval."""
    fits = []
    for radius, surface in sector_profiles(x, y, top, centre, n_sectors, bin_width_m):
        if len(radius) >= 3:
            try:
                fits.append(flank_angle(radius, surface, base_m, flank))
            except PotatodemError:
                continue
    if len(fits) < 2:
        raise PotatodemError(
            f"the angle needs at least two sectors with a flank, found {len(fits)}: "
            "the pile is too small for this bin width"
        )
    angles = np.array([f.angle_deg for f in fits])
    mean = float(angles.mean())
    sd = float(angles.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, len(angles) - 1) * sd / math.sqrt(len(angles)))
    return {
        "angle_deg": mean,
        "sd_deg": sd,
        "interval_deg": [mean - half, mean + half],
        "confidence": confidence,
        "sectors": len(fits),
        "sector_angles_deg": angles.tolist(),
        "flank_fraction": list(flank),
        "bin_width_m": bin_width_m,
    }
