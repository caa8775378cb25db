"""Planted bulk truths: does the angle alone claim the pair, and do the angle and the heap's
measures together recover it?

For each of ``potatodem synth``'s bulk cases (a planted (X5, X6); see
:mod:`potatodem.workflows.repose_synth`) and each of ``--seeds`` seeds, ten LIGGGHTS heaps
at the planted pair make a synthetic dataset, a row per heap. The inference is the
calibration's own (:func:`potatodem.fitting.region.likelihood_region` and
:func:`~potatodem.fitting.region.joint_region`, each recorded mean with its sd and n as read
by :func:`potatodem.workflows.repose.measured_heap`) on quadratic surfaces fitted to a
design the planted heaps share nothing with but the rig: the ``--levels`` x ``--levels``
grid of ``benchmarks/repose_second_observable.py`` over the factor ranges, ``--design-seeds``
piles a point, other seeds. (A whole ``calibrate repose`` per case would place its own
design; this scores the inference on one shared design.)

Prints per case and seed, for the angle alone: whether the planted pair lies in the band
and whether either factor is claimed (its interval under 90 % of its range); and for the
angle with each set of heap measures: each factor's 95 % interval, its width as a share of
the range, and whether it covers the planted value. Then the totals against the issue's
bar: the angle alone claims no pair and its band holds every truth; with the second
observable both factors are recovered within 20 % of their ranges, covering the truth.
Asserts nothing.

    python benchmarks/repose_planted.py --results potatodem-results/dutch15 \\
        --runs potatodem-results/runs --seeds 2 --workers 2
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.fitting import doe, region
from potatodem.presets import get_preset
from potatodem.workflows.repose import (
    CALIBRATED,
    ReposeCampaign,
    ReposeRig,
    base_values,
    factor_ranges,
    measured_angle,
    measured_heap,
)
from potatodem.workflows.repose_synth import BULK_CASES, generate_bulk

sys.path.insert(0, str(Path(__file__).parent))
from repose_second_observable import SEED0, grid_points  # noqa: E402  (the same grid's piles)

RECOVERED = 0.20  # of a factor's range: the bar for a recovered factor
SETS = (
    ("angle_deg",),
    ("angle_deg", "collapse_s"),
    ("angle_deg", "collapse_s", "height_mm", "runout_mm"),
)


def design_log(store, dataset, preset, values, ranges, levels, seeds, workers) -> list[dict]:
    rig = ReposeRig.from_dataset(dataset, preset, values)
    campaign = ReposeCampaign(store, rig, workers)
    jobs = [(p, SEED0 + s) for p in grid_points(values, ranges, levels) for s in range(seeds)]
    campaign.angles([p for p, _ in jobs], [s for _, s in jobs], "design")
    return campaign.log


def surfaces(log: list[dict], ranges) -> dict:
    """Per response, a quadratic in (X5, X6) over the design piles, as a region predictor."""
    levels = {n: (ranges[n][0], float(np.mean(ranges[n])), ranges[n][1]) for n in CALIBRATED}
    frame = pd.DataFrame(log)
    out = {}
    for response in ("angle_deg", "collapse_s", "height_mm", "runout_mm"):
        rows = frame[np.isfinite(frame[response].astype(float))]
        model = doe.QuadraticRSM(factors=levels).fit(
            rows[list(CALIBRATED)], rows[response].to_numpy()
        )

        def predict(pairs, model=model):
            return model.predict(np.asarray(pairs)), model.predict_se(np.asarray(pairs))

        out[response] = predict
    return out


def exact(predict):
    """The same surface with its standard error left out: what an unlimited design gives."""

    def without_se(pairs):
        mean, se = predict(pairs)
        return mean, np.zeros_like(se)

    return without_se


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--results", type=Path, default=None, help="calibrated results folder")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--levels", type=int, default=3)
    parser.add_argument("--design-seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=Path, required=True, help="run store (piles are kept)")
    parser.add_argument("--out", type=Path, default=Path("/tmp/repose-planted"))
    parser.add_argument(
        "--exact-design",
        action="store_true",
        help="also print each set with the surfaces' standard errors left out",
    )
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    store = RunStore(args.runs)
    values, _ = base_values(dataset, args.results)
    ranges = factor_ranges(dataset)
    box = {n: tuple(ranges[n]) for n in CALIBRATED}
    log = design_log(
        store, dataset, preset, values, ranges, args.levels, args.design_seeds, args.workers
    )
    predicts = surfaces(log, ranges)
    print(
        f"design: {len(log)} piles on a {args.levels} x {args.levels} grid over X5 {box['X5']}, "
        f"X6 {box['X6']} ({args.preset}); other factors "
        + ", ".join(f"{n} {values[n]:.4g}" for n in ("X1", "X2", "X3", "X4"))
    )
    tally = {"band_holds": 0, "claimed_alone": 0, "cases": 0}
    tally.update({s: {"covered": 0, "recovered": 0} for s in SETS[1:]})
    for case, seed in itertools.product(BULK_CASES.values(), range(args.seeds)):
        folder, answer = generate_bulk(
            case,
            dataset,
            preset,
            store,
            args.out / f"{case.id}-{seed}",
            seed,
            values={n: values[n] for n in ("X1", "X2", "X3", "X4")},
            workers=args.workers,
        )
        synthetic = load_dataset(folder)
        angle, sd, n = measured_angle(synthetic)
        heap = measured_heap(synthetic)
        measured = {"angle_deg": (angle, sd**2 / n)}
        measured.update({f: (rec["mean"], rec["sd"] ** 2 / rec["n"]) for f, rec in heap.items()})
        truth = np.array([[case.truth["X5"], case.truth["X6"]]])
        z = region.z_scores(predicts["angle_deg"], truth, angle, sd**2 / n)[0]
        tally["cases"] += 1
        tally["band_holds"] += int(abs(z) <= region.Z95)
        head = (
            f"{case.id} seed {seed}: planted X5 {case.truth['X5']:g}, X6 {case.truth['X6']:g}; "
            f"angle {angle:.2f} ± {sd:.2f}° (n {n}), collapse "
            f"{heap['collapse_s']['mean']:.3f} ± {heap['collapse_s']['sd']:.3f} s"
        )
        print(head)
        runs = [(names, False) for names in SETS]
        if args.exact_design:
            runs += [(names, True) for names in SETS[1:]]
        for names, no_se in runs:
            models = {k: exact(predicts[k]) if no_se else predicts[k] for k in names}
            joint = region.joint_region(models, {k: measured[k] for k in names}, box)
            parts, covered, recovered = [], True, True
            for f in CALIBRATED:
                iv = joint["intervals"][f]
                low, high = iv["interval"]
                hit = low <= case.truth[f] <= high
                covered &= hit
                recovered &= hit and iv["fraction_of_range"] <= RECOVERED
                parts.append(
                    f"{f} [{low:.3g}, {high:.3g}] {iv['fraction_of_range']:.0%}"
                    + (" covers" if hit else " MISSES")
                )
            if names == ("angle_deg",):
                claimed = any(joint["intervals"][f]["determined"] for f in CALIBRATED)
                tally["claimed_alone"] += int(claimed)
                extra = f"; band holds the truth: {abs(z) <= region.Z95} (z {z:+.2f})"
                extra += "; a factor claimed" if claimed else "; no factor claimed"
            elif not no_se:
                tally[names]["covered"] += int(covered)
                tally[names]["recovered"] += int(recovered)
                extra = f"; chi² at best {joint['best']['chi2']:.2f}"
            else:
                extra = " (the design's se left out)"
            label = " + ".join(names).replace("angle_deg", "angle")
            print(f"  {label:38s} " + "; ".join(parts) + extra)
    cases = tally["cases"]
    print(
        f"angle alone: band holds the truth {tally['band_holds']}/{cases}; "
        f"a factor claimed {tally['claimed_alone']}/{cases}"
    )
    for names in SETS[1:]:
        t = tally[names]
        print(
            f"{' + '.join(names)}: both intervals cover the truth {t['covered']}/{cases}; "
            f"both within {RECOVERED:.0%} of their ranges and covering {t['recovered']}/{cases}"
        )
    print(f"(95 % intervals; {math.ceil(cases)} case-seeds)")


if __name__ == "__main__":
    main()
