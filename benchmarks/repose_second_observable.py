"""Which second bulk observable breaks the tie the angle of repose leaves between X5 and X6?

One angle fixes a curve of equivalent (tuber-tuber static friction X5, rolling friction
X6) pairs. This runs piles on a ``--levels`` x ``--levels`` grid over the two factors'
ranges (the other four at the calibrated values in ``--results``, else the dataset's),
``--seeds`` piles a point, and reads from every final pile the quantities a laboratory can
record beside the angle (:func:`potatodem.experiments.repose_angle.pile_shape`): the heap's
height, the radius where its flank meets the plate, the radii holding half and nine tenths
of the tubers, the run-out of the farthest tubers, and the time the heap takes to come to
rest after the lift. For each it fits a quadratic in (X5, X6) and prints:

- the pile-to-pile sd (pooled over the grid's replicate piles);
- its change across each factor's range, in sds;
- ``along``: its change along the angle's own equivalence curve across the box, in sds
  (the curve's tangent from the angle's fitted gradient at the centre): the tie-breaking
  power;
- the expected 95 % half-widths of X5 and X6, in fractions of their ranges, when the
  angle and that observable are both recorded over ``--lab-piles`` piles (linearised
  Fisher information at the centre, sds as simulated).

Asserts nothing.

    python benchmarks/repose_second_observable.py --levels 3 --seeds 3 --workers 2 \\
        --results potatodem-results/dutch15 --runs potatodem-results/runs
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from pathlib import Path

import numpy as np
from potatodem.campaign import RunStore, execute
from potatodem.datasets import load_dataset
from potatodem.experiments.repose_angle import SHAPE_OBSERVABLES, pile_shape
from potatodem.presets import get_preset
from potatodem.workflows.repose import ReposeRig, base_values, factor_ranges

SEED0 = 5000  # seeds of this benchmark's piles (clear of the calibration's)


def grid_points(values, ranges, levels: int) -> list[dict]:
    """The grid's points over the X5 and X6 ranges, the other factors at ``values``."""
    return [
        {**values, "X5": float(a), "X6": float(b)}
        for a, b in itertools.product(
            np.linspace(*ranges["X5"], levels), np.linspace(*ranges["X6"], levels)
        )
    ]


def grid_piles(store, dataset, preset_name, values, ranges, levels, seeds, workers):
    preset = get_preset(preset_name)
    rig = ReposeRig.from_dataset(dataset, preset, values)
    points = grid_points(values, ranges, levels)
    jobs = [(p, SEED0 + s) for p in points for s in range(seeds)]
    specs = [
        rig.spec(p, seed, f"second observable X5 {p['X5']:g} X6 {p['X6']:g}") for p, seed in jobs
    ]
    started = time.perf_counter()
    outcomes = execute(store, specs, workers)
    print(
        f"{len(specs)} piles in {time.perf_counter() - started:.0f} s of wall time "
        f"({sum(o.reused for o in outcomes)} reused, {workers} at a time)"
    )
    rows = []
    for (p, seed), outcome in zip(jobs, outcomes, strict=True):
        obs = outcome.result["observables"]
        rows.append(
            {
                "X5": p["X5"],
                "X6": p["X6"],
                "seed": seed,
                "wall_s": float(outcome.result["engine"]["wall_time_s"]),
                **pile_shape(obs, outcome.run_dir),
            }
        )
    return rows


def quadratic(x5, x6):
    return np.column_stack([np.ones_like(x5), x5, x6, x5 * x5, x6 * x6, x5 * x6])


def analyse(rows, ranges, lab_piles: int) -> None:
    x5 = np.array([r["X5"] for r in rows])
    x6 = np.array([r["X6"] for r in rows])
    # coded units over each range: -1 .. 1
    c = {
        n: (np.array([r[n] for r in rows]) - np.mean(ranges[n])) / (np.ptp(ranges[n]) / 2)
        for n in ("X5", "X6")
    }
    design = quadratic(c["X5"], c["X6"])
    keys = sorted({(a, b) for a, b in zip(x5, x6, strict=True)})
    fits = {}
    for name in SHAPE_OBSERVABLES:
        y = np.array([r[name] for r in rows], dtype=float)
        ok = np.isfinite(y)
        beta, *_ = np.linalg.lstsq(design[ok], y[ok], rcond=None)
        groups = [y[ok & (x5 == a) & (x6 == b)] for a, b in keys]
        dof = sum(len(g) - 1 for g in groups if len(g) > 1)
        ss = sum(((g - g.mean()) ** 2).sum() for g in groups if len(g) > 1)
        sd = math.sqrt(ss / dof) if dof else float("nan")
        fits[name] = (beta, sd, dof)
    beta_a, sd_a, _ = fits["angle_deg"]
    grad_a = np.array([beta_a[1], beta_a[2]])  # per coded unit, at the centre
    tangent = np.array([-grad_a[1], grad_a[0]]) / np.linalg.norm(grad_a)
    # the curve's length across the coded box (a chord through the centre along the tangent)
    chord = 2.0 / max(abs(tangent[0]), abs(tangent[1]))
    print(
        f"angle's gradient at the centre: {grad_a[0]:+.2f} deg per half X5 range, "
        f"{grad_a[1]:+.2f} per half X6 range; equivalence tangent "
        f"({tangent[0]:+.2f}, {tangent[1]:+.2f}) in coded units, chord {chord:.2f}"
    )
    print(
        f"{'observable':18s} {'unit':>4s} {'mean':>9s} {'pile sd':>9s} {'dof':>4s} "
        f"{'X5 range/sd':>11s} {'X6 range/sd':>11s} {'along/sd':>9s} "
        f"{'X5 95%':>7s} {'X6 95%':>7s}"
    )
    for name, (beta, sd, dof) in fits.items():
        unit = SHAPE_OBSERVABLES[name]
        grad = np.array([beta[1], beta[2]])
        along = abs(grad @ tangent) * chord
        widths = ("", "")
        if name != "angle_deg" and np.isfinite(sd) and sd > 0:
            jac = np.array([grad_a / sd_a, grad / sd])  # per coded unit, whitened
            fisher = lab_piles * jac.T @ jac
            try:
                cov = np.linalg.inv(fisher)
                # coded unit = half the range: 95 % half-width in fractions of the range
                widths = tuple(f"{1.96 * math.sqrt(cov[k, k]) / 2:.2f}" for k in (0, 1))
            except np.linalg.LinAlgError:
                widths = ("inf", "inf")
        mean = float(np.nanmean([r[name] for r in rows]))
        print(
            f"{name:18s} {unit:>4s} {mean:9.4g} {sd:9.3g} {dof:4d} "
            f"{2 * grad[0] / sd:+11.2f} {2 * grad[1] / sd:+11.2f} {along / sd:9.2f} "
            f"{widths[0]:>7s} {widths[1]:>7s}"
        )
    print(f"recorded together over {lab_piles} laboratory piles (95 % half-widths, of the range):")
    for names in COMBINATIONS:
        if all(np.isfinite(fits[n][1]) for n in names):
            w5, w6 = combined_widths(fits, names, lab_piles)
            print(f"  {' + '.join(names):48s} X5 {w5:5.2f}  X6 {w6:5.2f}")


def combined_widths(fits, names, lab_piles: int) -> tuple[float, float]:
    """Expected 95 % half-widths of X5 and X6 (fractions of their ranges) when ``names`` are
    recorded together over ``lab_piles`` piles: linearised Fisher information at the
    centre, each observable's pile sd as simulated, the observables taken independent."""
    jac = np.array([np.array([fits[n][0][1], fits[n][0][2]]) / fits[n][1] for n in names])
    try:
        cov = np.linalg.inv(lab_piles * jac.T @ jac)
    except np.linalg.LinAlgError:
        return float("inf"), float("inf")
    return tuple(1.96 * math.sqrt(cov[k, k]) / 2 for k in (0, 1))


COMBINATIONS = (
    ("angle_deg", "collapse_s"),
    ("angle_deg", "height_mm"),
    ("angle_deg", "runout_mm"),
    ("angle_deg", "collapse_s", "height_mm"),
    ("angle_deg", "collapse_s", "runout_mm"),
    ("angle_deg", "collapse_s", "height_mm", "runout_mm"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--results", type=Path, default=None, help="calibrated results folder")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--levels", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--lab-piles", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=Path, required=True, help="run store (piles are kept)")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    values, _ = base_values(dataset, args.results)
    ranges = factor_ranges(dataset)
    print("factors: " + ", ".join(f"{k} = {v:.4g}" for k, v in sorted(values.items())))
    print(f"grid: X5 {ranges['X5']}, X6 {ranges['X6']}, {args.levels} levels, {args.seeds} seeds")
    rows = grid_piles(
        RunStore(args.runs),
        dataset,
        args.preset,
        values,
        ranges,
        args.levels,
        args.seeds,
        args.workers,
    )
    print(f"{np.mean([r['wall_s'] for r in rows]):.0f} s a pile (LIGGGHTS wall)")
    analyse(rows, ranges, args.lab_piles)


if __name__ == "__main__":
    main()
