"""Cost of one repose run at each fidelity, and the two calibration routes side by side.

Part 1 runs one pile per preset (a fresh run store unless ``--runs`` is given) and prints
its clumps, spheres, simulated time, time step, LIGGGHTS loop and wall time and the
sphere-steps per second; ``--extrapolate`` names presets that are only estimated from the
measured rate (the paper preset's full rig takes a quarter of an hour or more per pile).

Part 2 runs the DoE route and the sequential route on the same simulator and fidelity
(``--route-preset``) into one run store (``--runs``; the demo's store makes the DoE route
free when ``make demo`` ran before) and prints each route's DEM runs and the achieved
angle error of its confirmation piles. Asserts nothing.

    python benchmarks/repose.py --presets smoke quick --extrapolate paper \\
        --route-preset quick --runs potatodem-results/runs --workers 2
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.experiments import repose
from potatodem.presets import get_preset
from potatodem.workflows.repose import ReposeCampaign, ReposeRig, base_values, calibrate_repose


def pile_cost(dataset, preset_name: str, store: RunStore) -> dict:
    preset = get_preset(preset_name)
    base, _ = base_values(dataset, None)
    rig = ReposeRig.from_dataset(dataset, preset, base)
    campaign = ReposeCampaign(store, rig)
    start = time.perf_counter()
    angle = float(campaign.angles([base], [0], "benchmark")[0])
    wall = time.perf_counter() - start
    outcome = campaign.outcomes[0]
    obs = outcome.result["observables"]
    dt = outcome.spec.parameters["time_step_s"]
    steps = obs["simulated_time_s"] / dt
    loop = outcome.result["engine"]["loop_time_s"]
    return {
        "preset": preset_name,
        "rig": rig.geometry.describe(rig.mix),
        "clumps": obs["n_kept"],
        "spheres": obs["n_spheres"],
        "simulated_s": obs["simulated_time_s"],
        "dt_s": dt,
        "loop_s": loop,
        "wall_s": wall if not outcome.reused else outcome.result["engine"]["wall_time_s"],
        "sphere_steps_per_s": obs["n_spheres"] * steps / loop,
        "angle_deg": angle,
        "height_m": rig.geometry.height_m,
    }


def estimate(dataset, preset_name: str, rate: float, reference: dict) -> dict:
    preset = get_preset(preset_name)
    base, _ = base_values(dataset, None)
    rig = ReposeRig.from_dataset(dataset, preset, base)
    g = rig.geometry
    spheres = g.n_clumps * preset.repose_clump_spheres
    spec = repose.repose_spec(rig.base, rig.mix, g, preset, "estimate")
    dt = spec.parameters["time_step_s"]
    # simulated time: the measured reference's, scaled with the rig's height (the lift
    # dominates it and lasts column height / lift speed)
    simulated = reference["simulated_s"] * g.height_m / reference["height_m"]
    return {
        "preset": preset_name,
        "rig": g.describe(rig.mix),
        "spheres": spheres,
        "dt_s": dt,
        "simulated_s": simulated,
        "loop_s": spheres * simulated / dt / rate,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=["smoke", "quick"])
    parser.add_argument("--extrapolate", nargs="*", default=["paper"])
    parser.add_argument("--route-preset", default=None, help="run both routes at this preset")
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--runs", type=Path, default=None, help="run store [default: fresh]")
    parser.add_argument("--results", type=Path, default=None, help="the demo's results folder")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(args.runs or Path(tmp) / "runs")
        rate = reference = None
        for name in args.presets:
            row = pile_cost(dataset, name, store)
            rate, reference = row["sphere_steps_per_s"], row
            print(
                f"{name}: {row['rig']}\n  {row['clumps']} clumps, {row['spheres']} spheres, "
                f"{row['simulated_s']:.2f} s simulated at dt {row['dt_s']:.3g} s: loop "
                f"{row['loop_s']:.1f} s, wall {row['wall_s']:.1f} s, "
                f"{row['sphere_steps_per_s'] / 1e6:.2f} M sphere-steps/s; angle "
                f"{row['angle_deg']:.2f}°"
            )
        for name in args.extrapolate:
            if rate is None:
                break
            row = estimate(dataset, name, rate, reference)
            print(
                f"{name} (estimated from {rate / 1e6:.2f} M sphere-steps/s): {row['rig']}\n"
                f"  {row['spheres']} spheres, about {row['simulated_s']:.1f} s simulated at dt "
                f"{row['dt_s']:.3g} s: about {row['loop_s'] / 60:.0f} min per pile on one core"
            )
        if args.route_preset:
            preset = get_preset(args.route_preset)
            for route in ("doe", "sequential"):
                start = time.perf_counter()
                result = calibrate_repose(
                    dataset,
                    preset,
                    store,
                    Path(tmp) / route,
                    results_dir=args.results,
                    route=route,
                    workers=args.workers,
                )
                wall = time.perf_counter() - start
                c, conf = result["calibrated"], result["confirm"]
                print(
                    f"route {route} ({args.route_preset}): {result['runs']['total']} DEM runs "
                    f"{result['runs']['by_stage']}, {wall:.0f} s wall "
                    f"({result['provenance']['runs']['reused']} reused); X5 "
                    f"{c['X5']['value']:.4f}, X6 {c['X6']['value']:.4f}; confirmation "
                    f"{conf['mean_deg']:.2f}° ± {conf['sd_deg']:.2f}° (n = "
                    f"{len(conf['angles_deg'])}): error {conf['error_deg']:+.2f}° "
                    f"({conf['relative_error_percent']:.2f} %)"
                )


if __name__ == "__main__":
    main()
