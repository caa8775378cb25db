"""How few spheres per clump keep the angle of repose of the 26-sphere clumps?

Runs ``--seeds`` piles of the ``--preset`` rig (default ``quick``: the quarter rig between
mirror planes, 250 clumps standing for 1000) for each ``--spheres`` count, the clump mix
rebuilt at that resolution and everything else the preset's, at one contact set (default:
the calibrated X1-X4 in ``--results`` and the card's pair of ``QUICK_VS_PAPER``). Prints
each arm's angles, mean and sd and wall time a pile, and each arm's difference from the
finest (the largest count) with its 95 % Welch interval, said to be within the finest
arm's pile scatter when the whole interval lies inside ± its sd. The fewest spheres that
are within it is the answer at this rig; the study's whole rig (paper) is not run here.
Asserts nothing.

    python benchmarks/repose_spheres.py --spheres 6 10 16 26 --seeds 8 --workers 2 \\
        --results potatodem-results/dutch15 --runs potatodem-results/runs
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from potatodem.campaign import RunStore, execute
from potatodem.datasets import load_dataset
from potatodem.presets import get_preset
from potatodem.workflows.repose import QUICK_VS_PAPER, ReposeRig, base_values

sys.path.insert(0, str(Path(__file__).parent))
from repose_scale import summary, welch  # noqa: E402  (a sibling script's statistics)


def arm(store, dataset, preset, values, spheres: int, seeds: int, workers: int) -> list[dict]:
    arm_preset = replace(preset, repose_clump_spheres=spheres)
    rig = ReposeRig.from_dataset(dataset, arm_preset, values)
    specs = [rig.spec(values, s, f"spheres {spheres} seed {s}") for s in range(seeds)]
    started = time.perf_counter()
    outcomes = execute(store, specs, workers)
    print(f"{spheres} spheres: {len(specs)} piles in {time.perf_counter() - started:.0f} s wall")
    return [
        {
            "seed": s,
            "angle_deg": float(o.result["observables"]["angle_deg"]),
            "wall_s": float(o.result["engine"]["wall_time_s"]),
            "n_lost": int(o.result["observables"]["n_lost"]),
            "reused": o.reused,
        }
        for s, o in enumerate(outcomes)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--results", type=Path, default=None, help="calibrated results folder")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--spheres", type=int, nargs="+", default=[6, 10, 16, 26])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=Path, required=True, help="run store (piles are kept)")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    values, _ = base_values(dataset, args.results)
    values.update({n: QUICK_VS_PAPER["factors"][n] for n in ("X5", "X6")})
    print("factors: " + ", ".join(f"{k} = {v:.4g}" for k, v in sorted(values.items())))
    store, preset = RunStore(args.runs), get_preset(args.preset)
    stats = {}
    for spheres in sorted(args.spheres):
        rows = arm(store, dataset, preset, values, spheres, args.seeds, args.workers)
        stats[spheres] = summary(f"{spheres} spheres", rows)
    finest = max(stats)
    sd = stats[finest][1]
    fewest = None
    for spheres in sorted(stats):
        if spheres == finest:
            continue
        diff, half, dof = welch(stats[finest], stats[spheres])
        within = -sd <= diff - half and diff + half <= sd
        if within and fewest is None:
            fewest = spheres
        print(
            f"{spheres} - {finest} spheres: {diff:+.2f} deg [{diff - half:+.2f}, "
            f"{diff + half:+.2f}] (Welch, {dof:.1f} dof): "
            + ("within" if within else "not within")
            + f" +/- the {finest}-sphere piles' sd ({sd:.2f} deg)"
        )
    print(
        f"fewest spheres within the {finest}-sphere scatter: {fewest}"
        if fewest is not None
        else f"no count below {finest} is shown within the {finest}-sphere scatter at "
        f"{args.seeds} piles an arm"
    )


if __name__ == "__main__":
    main()
