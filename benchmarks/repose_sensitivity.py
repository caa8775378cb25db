"""How far the angle of repose moves under the catalogue's cut-face cohesion (simplified
JKR, ``cohesion sjkr``, between flesh spheres only), against the pile-to-pile scatter and
the inter-tuber friction change that would hide it.

Every arm builds piles of the dataset's clump mix at the repose calibration's confirmed
point (the results folder's ``repose-doe`` or ``repose-sequential``; else the dataset's
contact table) at ``--preset`` (default ``quick``, the demo's fidelity), with seeds from
the calibration's confirmation seeds on, so the confirmation piles of a ``make demo`` run
store are the baseline's first piles. The friction arm raises the tuber-tuber static
friction (X5) by ``--friction-step`` to give the angle's slope. Prints each arm's mean
angle and sd, its shift from the baseline with the standard error, the friction change
that gives the same shift, and the smallest shift ten piles per arm would show at two
standard errors. Asserts nothing.

    python benchmarks/repose_sensitivity.py
    python benchmarks/repose_sensitivity.py --cohesion 3e4 1e5 --piles 8 --workers 2

Measured on the 2-core VM, quick (the study's cylinder, a quarter of it between mirror
planes, 250 clumps standing for 1000), at the demo's confirmed point (X5 0.500, X6 0.092),
8 piles per arm, 506 s wall for 19 new piles (5 baseline piles reused from the demo's
confirmation), LIGGGHTS 3.8.0:

    arm                            piles   angle    sd            shift
    baseline                        8/8    25.89  2.55   +0.00 +-  1.27
    flesh cohesion 100000 J/m3      8/8    24.29  1.92   -1.61 +-  1.13
    X5 + 0.1                        8/8    23.24  3.11   -2.65 +-  1.42

Neither shift is resolved at two standard errors, not even the friction step's (the slope
d angle / d X5 = -26 +- 14 deg is not resolved, so no hiding change is given): a pile
scatters by 2.6 deg, and ten piles per arm would show a shift of 2.3 deg at best. Flesh-only
cohesion at the catalogue's upper bound (Bond number about 0.6 on a resting flesh contact)
moves the angle by less than one pile's scatter: cut faces are a small share of a pile's
contacts. The angle of repose cannot diagnose it at this fidelity.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cli"))

from potatodem.campaign import RunStore, execute  # noqa: E402
from potatodem.datasets import load_dataset  # noqa: E402
from potatodem.experiments import repose  # noqa: E402
from potatodem.presets import get_preset  # noqa: E402
from potatodem.workflows.repose import (  # noqa: E402
    CONFIRM_SEED,
    ReposeRig,
    calibrated_values,
    factor_card,
)


def angles(rig: ReposeRig, store, values, seeds, cohesion: float, workers: int) -> np.ndarray:
    """The angle of every pile (NaN: no flank to fit) at ``values`` and ``cohesion``."""
    card = factor_card(rig.base, values)
    specs = [
        repose.repose_spec(
            card,
            rig.mix,
            rig.geometry,
            rig.preset,
            f"repose sensitivity k {cohesion:g} seed {s}",
            seed=s,
            cohesion_flesh_j_m3=cohesion,
        )
        for s in seeds
    ]
    outcomes = execute(store, specs, workers=workers)
    return np.array([float(o.result["observables"]["angle_deg"]) for o in outcomes])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="dutch15")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--results", type=Path, default=ROOT / "potatodem-results" / "dutch15")
    ap.add_argument("--cohesion", nargs="*", type=float, default=[1e5], help="J/m3")
    ap.add_argument("--friction-step", type=float, default=0.1)
    ap.add_argument("--piles", type=int, default=8, help="piles per arm")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=Path, default=ROOT / "potatodem-results" / "runs")
    args = ap.parse_args(argv)

    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    values, sources = calibrated_values(dataset, args.results)
    rig = ReposeRig.from_dataset(dataset, preset, values)
    store = RunStore(args.runs)
    seeds = list(range(CONFIRM_SEED, CONFIRM_SEED + args.piles))
    started = time.perf_counter()
    arms = [("baseline", angles(rig, store, values, seeds, 0.0, args.workers))]
    for k in args.cohesion:
        pile = angles(rig, store, values, seeds, k, args.workers)
        arms.append((f"flesh cohesion {k:g} J/m3", pile))
    raised = {**values, "X5": values["X5"] + args.friction_step}
    arms.append(
        (f"X5 + {args.friction_step:g}", angles(rig, store, raised, seeds, 0.0, args.workers))
    )
    wall = time.perf_counter() - started

    def stats(a):
        ok = a[np.isfinite(a)]
        return ok, float(ok.mean()), float(ok.std(ddof=1)) if ok.size > 1 else float("nan")

    base, m0, s0 = stats(arms[0][1])
    raised_ok, m_f, s_f = stats(arms[-1][1])
    slope = (m_f - m0) / args.friction_step  # deg per unit X5
    slope_se = math.sqrt(s0 * s0 / base.size + s_f * s_f / raised_ok.size) / args.friction_step
    resolved = abs(slope) > 2.0 * slope_se  # else the hiding change is not given
    print(
        f"\nrepose sensitivity, {args.dataset} at {preset.name} "
        f"({rig.geometry.describe(rig.mix)}), X5 {values['X5']:.3f} ({sources['X5']}); "
        f"{args.piles} piles per arm, {wall:.0f} s wall; d angle / d X5 = {slope:.1f} +- "
        f"{slope_se:.1f} deg" + ("" if resolved else " (not resolved at two standard errors)")
    )
    print(f"{'arm':<30} {'piles':>5} {'angle':>7} {'sd':>5} {'shift':>16} {'X5 hiding it':>13}")
    for name, a in arms:
        ok, m, s = stats(a)
        se = math.sqrt(s * s / ok.size + s0 * s0 / base.size)
        hide = f"{(m - m0) / slope:+13.3f}" if resolved else f"{'-':>13}"
        row = f"{name:<30} {ok.size:>2}/{a.size:<2} {m:7.2f} {s:5.2f} {m - m0:+7.2f} +- {se:5.2f}"
        print(f"{row} {hide}")
    print(
        f"ten piles per arm show a shift of {2 * s0 * math.sqrt(2 / 10):.1f} deg at two "
        "standard errors (the baseline's pile-to-pile sd)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
