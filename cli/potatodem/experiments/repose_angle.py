"""Angle of repose from a pile: the same code for simulated piles and recorded profiles.

A pile's free surface is its height map: the top of the highest particle in each square
cell of the plate (``cell_m``, about half a tuber). The pile's height is a high quantile
of the map (``TOP_QUANTILE``: one tuber standing on end does not set it). Per azimuthal
sector, a straight line is fitted to the cells' heights against their distance from the
axis over the flank, excluding the top and the toe by height (between ``flank``
fractions of the pile's height above its base), and the angle is atan of the line's
slope. The pile's angle is the mean over sectors with a Student-t confidence interval;
the fit of all sectors' flank cells together is given beside it. A recorded profile
(radius vs height, one per camera view) goes through the same flank rule
(:func:`flank_angle`).

Measured on 250-clump quarter piles (quick preset): the sector mean scatters by about
2.5° from pile to pile at one parameter set, the scatter of the piles themselves (a
profile from the highest sphere per radial bin alone scattered by 4–6°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from potatodem.errors import PotatodemError

FLANK = (0.2, 0.8)  # fractions of the pile height bounding the flank fit
TOP_QUANTILE = 0.95  # of the height map's cells: the pile's height
CELL_M = 0.02  # height-map cell


@dataclass(frozen=True)
class FlankFit:
    angle_deg: float
    slope: float
    intercept_m: float
    n_points: int
    r2: float


def flank_angle(
    radius_m, surface_m, base_m: float = 0.0, flank=FLANK, height_m: float | None = None
) -> FlankFit:
    """Angle of one profile: line fit of surface height vs radius over the flank.

    ``radius_m`` and ``surface_m`` are the profile's points (any order); the flank is where
    the surface is between ``flank[0]`` and ``flank[1]`` of the pile's height above
    ``base_m`` (``height_m``; default: the profile's highest point). Raises when fewer than
    three points lie on the flank.
    """
    r = np.asarray(radius_m, dtype=float)
    z = np.asarray(surface_m, dtype=float) - base_m
    height = float(np.nanmax(z)) if height_m is None else float(height_m)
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


def height_map(x, y, top, cell_m: float = CELL_M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pile's surface: per occupied square cell, (cell-centre x, y, highest top).

    ``top`` is each particle's highest point (z + radius for spheres).
    """
    if not cell_m > 0:
        raise PotatodemError("the height map's cell must be positive")
    x, y, top = (np.asarray(v, dtype=float) for v in (x, y, top))
    ix, iy = np.floor(x / cell_m).astype(np.int64), np.floor(y / cell_m).astype(np.int64)
    cells, inverse = np.unique(np.stack([ix, iy], axis=1), axis=0, return_inverse=True)
    highest = np.full(len(cells), -np.inf)
    np.maximum.at(highest, inverse.ravel(), top)
    return (cells[:, 0] + 0.5) * cell_m, (cells[:, 1] + 0.5) * cell_m, highest


def sector_profiles(
    x,
    y,
    top,
    centre=(0.0, 0.0),
    n_sectors: int = 8,
    cell_m: float = CELL_M,
    arc_deg=(-180.0, 180.0),
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per azimuthal sector, (distance from ``centre``, height) of the height map's cells.

    The sectors split the azimuths ``arc_deg`` (default: the whole circle; ``(0, 90)`` for
    a quarter pile between mirror planes); cells outside the arc are left out.
    """
    lo, hi = (math.radians(a) for a in arc_deg)
    if not hi > lo:
        raise PotatodemError("the sectors' arc must have a positive width")
    cx, cy, heights = height_map(np.asarray(x) - centre[0], np.asarray(y) - centre[1], top, cell_m)
    r = np.hypot(cx, cy)
    azimuth = np.arctan2(cy, cx)
    inside = (azimuth >= lo - 1e-12) & (azimuth <= hi + 1e-12)
    sector = np.clip(((azimuth - lo) / (hi - lo) * n_sectors).astype(int), 0, n_sectors - 1)
    return [(r[inside & (sector == k)], heights[inside & (sector == k)]) for k in range(n_sectors)]


def pile_angle(
    x,
    y,
    top,
    base_m: float = 0.0,
    centre=(0.0, 0.0),
    n_sectors: int = 8,
    cell_m: float = CELL_M,
    flank=FLANK,
    confidence: float = 0.95,
    arc_deg=(-180.0, 180.0),
) -> dict:
    """Angle of repose of a pile of particles: per-sector flank fits, mean and interval."""
    profiles = sector_profiles(x, y, top, centre, n_sectors, cell_m, arc_deg)
    every = np.concatenate([z for _, z in profiles]) - base_m
    if len(every) == 0 or not np.nanmax(every) > 0:
        raise PotatodemError("the pile has no height above its base")
    height = float(np.quantile(every, TOP_QUANTILE))
    fits = []
    for radius, surface in profiles:
        if len(radius) >= 3:
            try:
                fits.append(flank_angle(radius, surface, base_m, flank, height))
            except PotatodemError:
                continue
    if len(fits) < 2:
        raise PotatodemError(
            f"the angle needs at least two sectors with a flank, found {len(fits)}: "
            "the pile is too small for this cell size"
        )
    angles = np.array([f.angle_deg for f in fits])
    mean = float(angles.mean())
    sd = float(angles.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, len(angles) - 1) * sd / math.sqrt(len(angles)))
    radius = np.concatenate([r for r, _ in profiles])
    z = every
    on = (z >= flank[0] * height) & (z <= flank[1] * height)
    pooled = stats.linregress(radius[on], z[on])
    return {
        "angle_deg": mean,
        "sd_deg": sd,
        "interval_deg": [mean - half, mean + half],
        "confidence": confidence,
        "sectors": len(fits),
        "sector_angles_deg": angles.tolist(),
        "sector_fits": [
            {"slope": f.slope, "intercept_m": f.intercept_m, "n_cells": f.n_points, "r2": f.r2}
            for f in fits
        ],
        "pooled_angle_deg": math.degrees(math.atan(-pooled.slope)),
        "pile_height_m": height + base_m,
        "flank_fraction": list(flank),
        "cell_m": cell_m,
        "arc_deg": list(arc_deg),
    }


# what a final pile gives beside its angle, each a quantity a laboratory can record on its
# heap (name -> unit): the second bulk observables' candidates
SHAPE_OBSERVABLES = {
    "angle_deg": "deg",
    "height_mm": "mm",
    "base_radius_mm": "mm",
    "r50_mm": "mm",
    "r90_mm": "mm",
    "runout_mm": "mm",
    "rest_time_s": "s",
    "collapse_s": "s",
}
RUNOUT_QUANTILE = 0.99  # of the tubers' distances from the axis: the farthest one in a hundred


def collapse_time(observables: dict, run_dir) -> float:
    """Seconds from the lift's start until the heap's top has fallen half the way from the
    filled column's top to the final heap's height (``pile_height_m``), from the run's
    records of the top during the lift and the final settle (``lift.txt``,
    ``settle_pile.txt``, a line each 553 steps); NaN when the top never falls that far."""
    import pandas as pd

    run_dir = Path(run_dir)
    frames = [
        pd.read_csv(run_dir / name, sep=" ")[["t_s", "top_m"]]
        for name in ("lift.txt", "settle_pile.txt")
        if (run_dir / name).is_file()
    ]
    if not frames:
        return float("nan")
    top = pd.concat(frames)
    t = top["t_s"].to_numpy() - float(observables["times_s"]["lift_start"])
    z = top["top_m"].to_numpy()
    final = float(observables["angle"].get("pile_height_m", float("nan")))
    level = z[0] - 0.5 * (z[0] - final)
    below = np.flatnonzero(z <= level)
    return float(t[below[0]]) if len(below) else float("nan")


def pile_shape(observables: dict, run_dir=None) -> dict:
    """The heap's measures from a repose run's observables (:func:`~potatodem.experiments.
    repose.extract`), in laboratory units:

    - ``height_mm``: the pile's height (the height map's top quantile, as for the angle);
    - ``base_radius_mm``: where the flank's line meets the plate, the sectors' mean;
    - ``r50_mm``, ``r90_mm``: the radii about the axis holding half and nine tenths of the
      tubers' centres;
    - ``runout_mm``: the :data:`RUNOUT_QUANTILE` quantile of those distances (the farthest
      tubers, less the odd one that rolled off);
    - ``rest_time_s``: from the cylinder leaving the heap to every sphere below the rest
      speed;
    - ``collapse_s``: :func:`collapse_time` (needs the run's folder, ``run_dir``; NaN
      without it).
    """
    angle = observables["angle"]
    xcm = np.asarray(observables["xcm_m"], dtype=float)
    r = np.hypot(xcm[:, 0], xcm[:, 1])
    fits = angle.get("sector_fits") or []
    base = [-f["intercept_m"] / f["slope"] for f in fits if f["slope"] < 0]
    times = observables["times_s"]
    return {
        "angle_deg": float(observables["angle_deg"]),
        "height_mm": 1e3 * float(angle.get("pile_height_m", float("nan"))),
        "base_radius_mm": 1e3 * float(np.mean(base)) if base else float("nan"),
        "r50_mm": 1e3 * float(np.quantile(r, 0.5)),
        "r90_mm": 1e3 * float(np.quantile(r, 0.9)),
        "runout_mm": 1e3 * float(np.quantile(r, RUNOUT_QUANTILE)),
        "rest_time_s": float(times["pile_settled"] - times["lifted"]),
        "collapse_s": float("nan") if run_dir is None else collapse_time(observables, run_dir),
    }
