"""Cost of the vibratory hopper per simulated second, the triangle count's effect, and a
longer check that the tubers climb and leave, faster at a higher voltage.

Part 1 (``--presets``): one run per preset (its bowl, clump resolution and tubers, at
``--voltage``) with the vibration cut to ``--seconds``; prints spheres, triangles, time
step, LIGGGHTS loop time per step while vibrating (each ``run`` of the deck's vibration
windows, fitted as base + per-sphere cost against the spheres left in the domain) and per
simulated second, and what the preset's whole sweep costs on one core.

Part 2 (``--faces``): the quick preset's run at several mesh resolutions (faces per turn):
loop time per step against the bowl's triangle count (two move/mesh fixes act on each).

Part 3 (``--climb``): the quick preset's bowl and tubers at 110 and 170 V with replicate
seeds, the full time limit: whether the tubers climb (the highest sphere reaches the
track's end), all leave, and the discharge time falls as the voltage rises. Point
``--runs`` at the store of ``potatodem validate hopper --preset quick`` to reuse its runs.

    python benchmarks/hopper.py --presets smoke quick paper --faces 24 36 72 --climb

Measured on the 2-core VM (LIGGGHTS 3.8.0, serial), 140 V, 3 s of vibration, with another
LIGGGHTS job on the machine (load average 1.2-2.0; in brackets a repeat at load 3.5):

    preset  bowl          tubers x spheres  triangles  dt        ms/step        loop s per sim. s
    smoke   300 x 144 mm   3 x  6            124       1.32e-4   0.027 (0.056)  0.21 (0.43)
    quick   500 x 240 mm  20 x 10            384       1.01e-4   0.092 (0.220)  0.91 (2.19)
    paper   500 x 240 mm  60 x 26            384       6.22e-5   0.259 (0.494)  4.17 (7.95)

    triangles (quick, 200 spheres): 24 / 36 / 72 faces per turn = 170 / 384 / 1054 triangles:
    0.061 / 0.092 / 0.199 ms per step, 157 ns per bowl triangle per step (two move/mesh fixes
    and the wall contact); at 36 faces per turn the bowl is about two thirds of a quick step.
    (At load 3.4: 0.064 / 0.188 / 0.384 ms.) Fitted cost model (experiments/hopper.py):
    5 us + 0.133 us per sphere + 0.157 us per triangle per step. (The first set was measured
    before the wall's rings were aligned across the notch: 384 triangles at 36 faces per
    turn, 394 since; the repeats have 394.)

    whole sweeps on one core: smoke 2 runs, under a minute; quick 14 runs of at most 50 s:
    at most 11 min (measured: 649 s of loop time for 474 s simulated, 14 min wall at load
    2-3.7); paper 70 runs of 60 s: about 5 h (clean) to 9 h (loaded).

    climb (quick, 110 and 170 V, seeds 0 and 1): the highest sphere reached 223-227 mm (the
    track's end is at 189 mm), all 20 tubers left through the chute in every run (none over
    the rim), discharge 40.4 / 48.1 s at 110 V and 28.2 / 28.2 s at 170 V.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.experiments import hopper
from potatodem.materials import card_from_dataset
from potatodem.presets import get_preset
from potatodem.workflows.hopper import (
    HopperProtocol,
    hopper_mix,
    read_amplitude_table,
)

LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms")


def vibration_loops(log_text: str) -> np.ndarray:
    """(loop time, steps, atoms) of every ``run`` after the vibration started."""
    start = log_text.find("\nPHASE vibrate")
    rows = [(float(t), int(n), int(a)) for t, n, a in LOOP.findall(log_text[start:])]
    return np.array([r for r in rows if r[1] > 0])


def one_run(dataset, preset, store, voltage, seconds, n_tubers=None, seed=0) -> dict:
    rig = hopper.HopperRig.from_dataset(dataset, preset)
    amplitude = read_amplitude_table(dataset).z0_m(voltage)
    mix = hopper_mix(dataset, preset)
    protocol = HopperProtocol.from_dataset(dataset, preset)
    n = n_tubers or protocol.discharge_tubers
    spec = hopper.hopper_spec(
        card_from_dataset(dataset),
        mix,
        rig,
        preset,
        amplitude,
        n,
        seconds,
        f"benchmark {preset.name} {voltage:g} V",
        seed=seed,
    )
    start = time.perf_counter()
    outcome = store.run(spec)
    wall = time.perf_counter() - start
    loops = vibration_loops((outcome.run_dir / "log.liggghts").read_text())
    per_step = loops[:, 0] / loops[:, 1]
    loaded = loops[:, 2] == loops[:, 2].max()  # windows with every sphere still in
    obs = outcome.result["observables"]
    dt = spec.parameters["time_step_s"]
    return {
        "preset": preset.name,
        "rig": rig.describe(),
        "tubers": n,
        "spheres": spec.parameters["n_spheres"],
        "triangles": spec.parameters["n_triangles"],
        "dt_s": dt,
        "loaded_step_s": float(np.median(per_step[loaded])),
        "fit": np.polyfit(loops[:, 2], per_step, 1) if len(set(loops[:, 2])) > 2 else None,
        "vibration_loop_s": float(loops[:, 0].sum()),
        "vibration_s": float(obs["vibrated_s"]),
        "loop_s": outcome.result["engine"]["loop_time_s"],
        "wall_s": wall if not outcome.reused else outcome.result["engine"]["wall_time_s"],
        "reused": outcome.reused,
        "observables": obs,
        "protocol": protocol,
    }


def part_presets(dataset, names, store, voltage, seconds) -> list[dict]:
    rows = []
    for name in names:
        preset = get_preset(name)
        row = one_run(dataset, preset, store, voltage, seconds)
        rows.append(row)
        per_sim = row["loaded_step_s"] / row["dt_s"]
        p = row["protocol"]
        runs = len(p.voltages_v) * p.replicates * (1 if p.discharge_tubers == p.flow_tubers else 2)
        sweep = runs * p.simulated_s * per_sim
        print(
            f"{name}: {row['rig']}\n  {row['tubers']} tubers, {row['spheres']} spheres, "
            f"{row['triangles']} triangles, dt {row['dt_s']:.3g} s: "
            f"{row['loaded_step_s'] * 1e3:.3f} ms per step loaded = {per_sim:.2f} s of loop "
            f"time per simulated second; {row['vibration_s']:.1f} s vibrated in "
            f"{row['vibration_loop_s']:.1f} s loop ({row['wall_s']:.1f} s wall"
            f"{', reused' if row['reused'] else ''})"
        )
        if row["fit"] is not None:
            slope, base = row["fit"]
            print(
                f"  per step = {base * 1e6:.0f} us + {slope * 1e6:.3f} us per sphere (fit over "
                "the windows as tubers leave)"
            )
        print(
            f"  the preset's sweep ({runs} runs of at most {p.simulated_s:g} s): at most "
            f"{sweep / 60:.0f} min on one core"
        )
    return rows


def part_faces(dataset, faces, store, voltage, seconds) -> list[dict]:
    rows = []
    for n in faces:
        preset = replace(get_preset("quick"), hopper_faces_per_turn=int(n))
        row = one_run(dataset, preset, store, voltage, seconds)
        rows.append(row)
        print(
            f"faces per turn {n}: {row['triangles']} triangles, "
            f"{row['loaded_step_s'] * 1e3:.3f} ms per step loaded "
            f"({row['spheres']} spheres)"
        )
    if len(rows) >= 2:
        tri = np.array([r["triangles"] for r in rows], dtype=float)
        cost = np.array([r["loaded_step_s"] for r in rows])
        slope, base = np.polyfit(tri, cost, 1)
        print(
            f"  per step = {base * 1e6:.0f} us + {slope * 1e9:.0f} ns per bowl triangle "
            f"(two move/mesh fixes and the wall contact on each); at 36 faces per turn "
            f"the bowl's share is {slope * tri[len(tri) // 2] / cost[len(tri) // 2]:.0%}"
        )
    return rows


def part_climb(dataset, store, seeds, voltages=(110.0, 170.0)) -> bool:
    preset = get_preset("quick")
    protocol = HopperProtocol.from_dataset(dataset, preset)
    times = {}
    ok = True
    for v in voltages:
        times[v] = []
        for seed in range(seeds):
            row = one_run(dataset, preset, store, v, protocol.simulated_s, seed=seed)
            obs = row["observables"]
            climbed = obs["highest_sphere_m"] >= obs["track_top_m"]
            times[v].append(obs["discharge_time_s"])
            t_d, flow = obs["discharge_time_s"], obs["mass_flow_kg_s"]
            print(
                f"{v:g} V seed {seed}: highest sphere {obs['highest_sphere_m'] * 1000:.0f} mm "
                f"(track top {obs['track_top_m'] * 1000:.0f} mm), {obs['n_passed']:.2f} of "
                f"{obs['n_loaded']} left ({obs['n_over_rim']:.2f} over the rim), discharge time "
                + (f"{t_d:.2f} s" if t_d is not None else "not reached")
                + (f", flow {flow * 1000:.1f} g/s" if flow is not None else "")
            )
            ok &= bool(climbed and obs["complete"])
    means = {
        v: np.mean([t for t in ts if t is not None]) if any(ts) else np.nan
        for v, ts in times.items()
    }
    falls = means[voltages[-1]] < means[voltages[0]]
    print(
        f"climb: tubers climbed and every one left: {'yes' if ok else 'NO'}; mean discharge "
        + ", ".join(f"{v:g} V {m:.2f} s" for v, m in means.items())
        + f": {'falls' if falls else 'does NOT fall'} as the voltage rises"
    )
    return ok and falls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=["smoke", "quick"])
    parser.add_argument("--faces", nargs="*", type=int, default=[])
    parser.add_argument("--climb", action="store_true")
    parser.add_argument("--seeds", type=int, default=2, help="replicates of the climb check")
    parser.add_argument("--voltage", type=float, default=140.0)
    parser.add_argument("--seconds", type=float, default=3.0, help="vibration per cost run")
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--runs", type=Path, default=None, help="run store [default: fresh]")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    print(
        f"load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())} "
        f"({os.cpu_count()} cores)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(args.runs or Path(tmp) / "runs")
        part_presets(dataset, args.presets, store, args.voltage, args.seconds)
        if args.faces:
            part_faces(dataset, args.faces, store, args.voltage, args.seconds)
        if args.climb:
            part_climb(dataset, store, args.seeds)
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
