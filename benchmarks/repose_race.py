"""Race a peer on the repose deck: coexist's CMA-ES (ACCES) against the DoE and sequential routes.

ACCES (PyPI ``coexist``, ``pip install -e .[race]``) optimises the free parameters of a
user script that sets ``error``. This writes such a script (the thin adapter: X5 and X6
free over the dataset's factor ranges, the other factors at the calibrated values in
``--results``; each evaluation one pile of the ``--preset`` repose deck through the run
store, seeded by ACCES's own ``access_id``; error = (angle - measured angle)^2), and runs
``Access.learn`` with ``--population`` solutions an epoch and ``--target-sigma``, stopped
at ``--max-runs`` piles if it has not stopped itself. Then ``--confirm`` piles at its final
mean (the seeds of the calibration's confirmation, so a pair the routes share reuses
them) give the angle there with its 95 % half-width.

Prints, per epoch, the CMA-ES mean, its sigma (in ranges) and the best pile so far; then a
table of the runs each method spent and what it reached: ACCES (this run), and the DoE and
sequential routes from their ``result.json`` (``--doe``, ``--sequential``: folders of
``calibrate repose`` runs on the same dataset and preset), each with its design runs, its
confirmation piles, the angle's 95 % half-width at its pair, and how many piles the stated
``--precision`` would need at the pooled pile sd. Asserts nothing.

    python benchmarks/repose_race.py --results potatodem-results/dutch15 \\
        --runs potatodem-results/runs --doe potatodem-results/dutch15/repose-doe \\
        --population 8 --max-runs 48 --work /tmp/race
"""

from __future__ import annotations

import argparse
import json
import math
import os
import textwrap
from pathlib import Path

import numpy as np
from scipy import stats

SCRIPT = """
# ACCESS PARAMETERS START
import coexist

parameters = coexist.create_parameters(
    variables=["X5", "X6"],
    minimums=[{lo5!r}, {lo6!r}],
    maximums=[{hi5!r}, {hi6!r}],
)
access_id = 0
# ACCESS PARAMETERS END

from pathlib import Path

from potatodem.campaign import RunStore, execute
from potatodem.datasets import load_dataset
from potatodem.presets import get_preset
from potatodem.workflows.repose import ReposeRig

values = {values!r}
values["X5"] = float(parameters.at["X5", "value"])
values["X6"] = float(parameters.at["X6", "value"])
dataset = load_dataset({dataset!r})
rig = ReposeRig.from_dataset(dataset, get_preset({preset!r}), values)
spec = rig.spec(values, {seed0!r} + int(access_id), f"race acces {{access_id}}")
outcome = execute(RunStore(Path({runs!r})), [spec], 1)[0]
angle = float(outcome.result["observables"]["angle_deg"])
error = (angle - {target!r}) ** 2
extra = {{"angle_deg": angle, "run": outcome.run_dir.name}}
"""

ACCES_SEED0 = 7000  # ACCES's piles: ACCES_SEED0 + access_id


def run_acces(args, values, ranges, target) -> list[dict]:
    import coexist

    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    script = work / "repose_acces.py"
    script.write_text(
        textwrap.dedent(SCRIPT).format(
            lo5=ranges["X5"][0],
            hi5=ranges["X5"][1],
            lo6=ranges["X6"][0],
            hi6=ranges["X6"][1],
            values={k: float(v) for k, v in values.items()},
            dataset=args.dataset,
            preset=args.preset,
            seed0=ACCES_SEED0,
            runs=str(args.runs.resolve()),
            target=float(target),
        )
    )
    access = coexist.Access(str(script))
    done = access.finished

    final = {}

    def finished(es):  # ACCES's own stop, or the run budget; keeps the latest mean
        final["mean"] = [float(v) for v in es.result.xfavorite * access.setup.scaling]
        final["stds"] = [float(v) for v in es.result.stds * access.setup.scaling]
        # es.countiter: the epochs told so far, run or (on a resumed run) read back
        return done(es) or es.countiter * args.population >= args.max_runs

    access.finished = finished
    cwd = os.getcwd()
    os.chdir(work)
    try:
        access.learn(
            num_solutions=args.population,
            target_sigma=args.target_sigma,
            random_seed=args.seed,
            verbose=1,
        )
    except ValueError:
        # ACCES reads its own files back at the end, which fails on a single epoch; the
        # run itself is in memory
        if access.progress.history is None or len(access.progress.epochs) != 1:
            raise
    finally:
        os.chdir(cwd)
    history = np.asarray(access.progress.history)  # X5, X6, error per run
    epochs = np.asarray(access.progress.epochs)  # mean and sigma per epoch
    rows = []
    for k in range(len(epochs)):
        chunk = history[: (k + 1) * args.population]
        best = chunk[np.argmin(chunk[:, -1])]
        rows.append(
            {
                "epoch": k,
                "runs": len(chunk),
                "mean": [float(v) for v in epochs[k, :2]],
                "sigma": [float(v) for v in epochs[k, 2:4]],
                "best": [float(best[0]), float(best[1])],
                "best_miss_deg": float(math.sqrt(best[-1])),
            }
        )
    rows.append({"epoch": len(epochs), "runs": len(history), **final, "final": True})
    return rows


def confirm(args, values, point, seeds) -> dict:
    from potatodem.campaign import RunStore, execute
    from potatodem.datasets import load_dataset
    from potatodem.presets import get_preset
    from potatodem.workflows.repose import CONFIRM_SEED, ReposeRig

    values = {**values, **point}
    rig = ReposeRig.from_dataset(load_dataset(args.dataset), get_preset(args.preset), values)
    specs = [rig.spec(values, CONFIRM_SEED + k, f"race confirm {k}") for k in range(seeds)]
    angles = np.array(
        [o.result["observables"]["angle_deg"] for o in execute(RunStore(args.runs), specs, 2)]
    )
    return half_width(angles)


def half_width(angles) -> dict:
    angles = np.asarray(angles, dtype=float)
    n, sd = len(angles), float(angles.std(ddof=1))
    return {
        "n": n,
        "mean_deg": float(angles.mean()),
        "sd_deg": sd,
        "half_deg": float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)),
    }


def needed(sd: float, precision: float) -> int:
    return math.ceil((1.96 * sd / precision) ** 2)


def route_row(folder: Path | None, name: str) -> dict | None:
    if folder is None:
        return None
    result = json.loads((Path(folder) / "result.json").read_text())
    by_stage = result["runs"]["by_stage"]
    conf = result["confirm"]
    design = sum(v for k, v in by_stage.items() if k != "confirm")
    point = {n: result["calibrated"][n]["value"] for n in ("X5", "X6")}
    return {
        "method": name,
        "design_runs": design,
        "confirm": half_width(conf["angles_deg"]),
        "point": point,
        "intervals": {n: result["calibrated"][n]["interval"] for n in ("X5", "X6")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--results", type=Path, default=None, help="calibrated results folder")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--runs", type=Path, required=True, help="run store (piles are kept)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/repose-race"))
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--target-sigma", type=float, default=0.1)
    parser.add_argument("--max-runs", type=int, default=48)
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--confirm", type=int, default=5)
    parser.add_argument("--precision", type=float, default=0.5)
    parser.add_argument(
        "--doe", type=Path, default=None, help="a calibrate repose --route doe folder"
    )
    parser.add_argument("--sequential", type=Path, default=None, help="a --route sequential folder")
    args = parser.parse_args()
    from potatodem.datasets import load_dataset
    from potatodem.workflows.repose import base_values, factor_ranges, measured_angle

    dataset = load_dataset(args.dataset)
    values, _ = base_values(dataset, args.results)
    ranges = factor_ranges(dataset)
    target = measured_angle(dataset)[0]
    epochs = run_acces(args, values, ranges, target)
    for row in epochs[:-1]:
        told = row["epoch"] * args.population
        print(
            f"epoch {row['epoch']}: the mean after {told} runs told X5 {row['mean'][0]:.4f}, "
            f"X6 {row['mean'][1]:.4f} (stds {row['sigma'][0]:.3g}, {row['sigma'][1]:.3g}); "
            f"the best of its first {row['runs']} piles X5 {row['best'][0]:.4f}, X6 "
            f"{row['best'][1]:.4f} ({row['best_miss_deg']:.2f}° off {target:g}°)"
        )
    last = epochs[-1]
    point = {"X5": last["mean"][0], "X6": last["mean"][1]}
    print(
        f"ACCES stopped after {last['runs']} runs at X5 {point['X5']:.4f}, X6 {point['X6']:.4f} "
        f"(stds {last['stds'][0]:.3g}, {last['stds'][1]:.3g})"
    )
    acces = {
        "method": f"coexist ACCES CMA-ES (population {args.population}, seed {args.seed})",
        "design_runs": last["runs"],
        "confirm": confirm(args, values, point, args.confirm),
        "point": point,
        "intervals": None,
    }
    rows = [
        r
        for r in (
            acces,
            route_row(args.doe, "DoE route"),
            route_row(args.sequential, "sequential route"),
        )
        if r
    ]
    print(
        f"| method | design runs | pair | angle at the pair (95 %) | confirmation piles | "
        f"piles for ±{args.precision:g}° | the pair's intervals |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        c = r["confirm"]
        iv = r["intervals"]
        print(
            f"| {r['method']} | {r['design_runs']} | X5 {r['point']['X5']:.3f}, X6 "
            f"{r['point']['X6']:.4f} | {c['mean_deg']:.2f}° ± {c['half_deg']:.2f}° | {c['n']} | "
            f"{needed(c['sd_deg'], args.precision)} (sd {c['sd_deg']:.2f}°) | "
            + (
                ", ".join(f"{n} [{v[0]:.3g}, {v[1]:.3g}]" for n, v in iv.items() if v)
                if iv and any(iv.values())
                else "none given"
            )
            + " |"
        )


if __name__ == "__main__":
    main()
