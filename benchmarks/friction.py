"""Wall time and LIGGGHTS loop time of the inclined-plane friction calibrations.

Runs the sliding and the rolling calibration on the bundled dataset at each preset, each
into a fresh run store, ``--workers`` LIGGGHTS processes at a time (default 1, so that the
serial sums compare with the wall time). Prints one block per calibration; asserts nothing.

    python benchmarks/friction.py --presets smoke quick --modes sliding rolling
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.presets import get_preset
from potatodem.workflows.friction import calibrate_friction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["smoke", "quick"])
    parser.add_argument("--modes", nargs="+", default=["sliding", "rolling"])
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    for preset_name in args.presets:
        preset = get_preset(preset_name)
        for mode in args.modes:
            with tempfile.TemporaryDirectory() as tmp:
                store = RunStore(Path(tmp) / "runs")
                start = time.perf_counter()
                result = calibrate_friction(
                    dataset, mode, preset, store, Path(tmp) / "out", workers=args.workers
                )
                wall = time.perf_counter() - start
                start = time.perf_counter()
                calibrate_friction(dataset, mode, preset, store, Path(tmp) / "out", workers=1)
                reused = time.perf_counter() - start
            report(result, wall, reused, args.workers)


def report(result: dict, wall: float, reused: float, workers: int) -> None:
    cal, conf, eng = result["calibrated"], result["confirmation"], result["engine"]
    runs = result["runs"]["count"]
    process, loop = eng["process_wall_time_s"], eng["loop_time_s"]
    interval = cal["interval_replicate_sd"] or [math.nan, math.nan]
    print(
        f"{result['mode']} @ {result['preset']}: {runs} LIGGGHTS runs "
        f"({len(result['protocol']['replicates'])} replicates), {workers} worker(s)"
    )
    print(
        f"  calibrated {cal['symbol']} = {cal['value']:.4f} [{interval[0]:.4f}, "
        f"{interval[1]:.4f}] vs tan = {result['plain_tan']['coefficient']:g} "
        f"({100 * result['plain_tan']['departure']:+.1f} %)"
    )
    print(
        f"  confirmation {conf['onset_angle_mean_deg']:.3f} ± {conf['onset_angle_sd_deg']:.3f}° "
        f"vs measured {conf['measured_angle_deg']:.3f}°"
    )
    print(f"  wall time of the calibration        {wall:8.2f} s")
    print(
        f"  sum of LIGGGHTS process wall times  {process:8.2f} s ({process / runs:.2f} s per run)"
    )
    print(f"  sum of LIGGGHTS loop times          {loop:8.2f} s ({loop / runs:.2f} s per run)")
    print(f"  LIGGGHTS start-up (process - loop)  {process - loop:8.2f} s")
    print(f"  rerun with every run reused         {reused:8.2f} s")


if __name__ == "__main__":
    main()
