"""How much the hopper's two diagnosed times move under physics the hopper diagnosis
refits only with a measured amplitude table: a cut-face friction against steel above the
skin's (the incline's
``cut-face-contact``) and a bulk sample's size spread beyond the measured specimens'
(``specimen-mass-size``'s ``size_spread``), against the design's own run-to-run scatter
and the amplitude gain that would absorb the shift.

Every variant runs the hopper diagnosis's amplitude design (its six amplitudes over the
placeholder table's 110-170 V, four seeds, the same limit and load) at ``--preset``
(default ``smoke``, the fidelity of the hopper benchmark cases); the baseline's runs are
the diagnosis's own, so a store used by ``potatodem diagnose`` is reused. Prints, per
variant, the mean shift of ln half-load time and ln discharge time over the design with
its standard error (runs of different variants are independent replicates), and the gain
on the amplitude that would move the baseline's half-load time as much (the surface's
slope d ln t / d ln z0).

    python benchmarks/hopper_sensitivity.py
    python benchmarks/hopper_sensitivity.py --friction-ratios 1.25 --size-spreads 0.15 0.3

Measured on the 2-core VM, smoke, 8 tubers, 24 runs per variant (the design's 6
amplitudes x seeds 0-3), LIGGGHTS 3.8.0, 622 s wall for the 48 new runs on one worker
beside another benchmark; d ln half / d ln z0 = -1.19 over the design:

    variant                          d ln half          d ln discharge     gain hiding it
    flesh-steel friction x 1.25      -0.041 +- 0.031    +0.033 +- 0.078    1.035
    size spread + 0.15               +0.011 +- 0.026    -0.015 +- 0.067    0.991
    size spread + 0.3                -0.063 +- 0.038    +0.006 +- 0.101    1.054

Every shift is within two standard errors of none, and an amplitude gain within 5.5 %
of 1 would hide the largest: at this fidelity and load the hopper's times cannot show
either effect (nor test an incline's cut-face friction against the hopper).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cli"))

from potatodem.campaign import RunStore  # noqa: E402
from potatodem.datasets import load_dataset  # noqa: E402
from potatodem.diagnosis import hopper_diag  # noqa: E402
from potatodem.presets import get_preset  # noqa: E402

VOLTS = (110.0, 170.0)  # the study's range: the design spans it with the diagnosis's margin
N_TUBERS = 8


def design_times(rig, label: str, deck: dict | None = None) -> np.ndarray:
    """(half, discharge) ln times of the diagnosis's amplitude design at no lag, with the
    deck variables ``deck`` (the cut-face friction ratio, the size spread) changed."""
    z_tab = rig.table_z0_m(np.array(VOLTS))
    lo, hi = hopper_diag.Z0_MARGIN[0] * z_tab.min(), hopper_diag.Z0_MARGIN[1] * z_tab.max()
    points = rig.design(lo, hi)
    specs = [
        rig.spec(z, {**d, **(deck or {})}, s, N_TUBERS, hopper_diag.TIME_LIMIT_S, f"{label} {z}")
        for z, d, s in points
    ]
    rows = []
    for (z, _, _), o in zip(points, rig.run(specs), strict=True):
        t = rig.times(o, N_TUBERS)
        if t["half_s"] is None or t["discharge_s"] is None:
            continue  # a stalled run: left out, as the surface does
        rows.append((np.log(z), np.log(t["half_s"]), np.log(t["discharge_s"])))
    return np.array(rows)


def shift(base: np.ndarray, other: np.ndarray) -> list[tuple[float, float]]:
    """Mean shift per component over the design, paired by amplitude level (the mean
    over seeds at each level, then over levels), with its standard error."""
    out = []
    levels = np.unique(base[:, 0])
    for c in (1, 2):
        d, var = [], []
        for u in levels:
            a, b = base[base[:, 0] == u, c], other[np.isclose(other[:, 0], u), c]
            if len(a) < 2 or len(b) < 2:
                continue
            d.append(b.mean() - a.mean())
            var.append(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        out.append((float(np.mean(d)), float(np.sqrt(np.sum(var)) / len(d))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="dutch15")
    ap.add_argument("--preset", default="smoke")
    ap.add_argument("--friction-ratios", nargs="*", type=float, default=[1.25])
    ap.add_argument("--size-spreads", nargs="*", type=float, default=[0.15, 0.3])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=Path, default=ROOT / "potatodem-results" / "runs")
    args = ap.parse_args(argv)

    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    rig = hopper_diag.HopperRigDiag(dataset, preset, RunStore(args.runs), args.workers)
    started = time.perf_counter()
    base = design_times(rig, "hopper diagnosis")
    # the half-load time's slope against ln z0 (a straight line over the design)
    slope = float(np.polyfit(base[:, 0], base[:, 1], 1)[0])
    variants = []
    for r in args.friction_ratios:
        times = design_times(rig, f"cut-face {r:g}", {"flesh_friction_ratio": r})
        variants.append((f"flesh-steel friction x {r:g}", times))
    for s in args.size_spreads:
        times = design_times(rig, f"spread {s:g}", {"size_spread": s})
        variants.append((f"size spread + {s:g}", times))

    print(
        f"\nhopper sensitivity, {args.dataset} at {preset.name}, {N_TUBERS} tubers, "
        f"{len(base)} baseline runs; d ln half / d ln z0 = {slope:.2f}; "
        f"{time.perf_counter() - started:.0f} s wall"
    )
    print(f"{'variant':<32} {'d ln half':>16} {'d ln discharge':>16} {'gain hiding it':>15}")
    for name, times in variants:
        (dh, eh), (dd, ed) = shift(base, times)
        print(
            f"{name:<32} {dh:+8.3f} +- {eh:.3f} {dd:+8.3f} +- {ed:.3f} {np.exp(dh / slope):>15.3f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
