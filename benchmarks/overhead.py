"""Where the time of a restitution calibration goes: the tool, LIGGGHTS start-up, the loop.

Runs the tuber–steel calibration on the bundled dataset into a fresh run store, one
LIGGGHTS process at a time (so the serial sums are comparable with the wall time), then
once more with every run reused. Prints the figures; asserts nothing.

    python benchmarks/overhead.py --preset quick
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.presets import get_preset
from potatodem.workflows.restitution import calibrate_tuber_steel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--dataset", default="dutch15")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(Path(tmp) / "runs")
        start = time.perf_counter()
        result = calibrate_tuber_steel(dataset, preset, store, Path(tmp) / "out", workers=1)
        wall = time.perf_counter() - start
        start = time.perf_counter()
        calibrate_tuber_steel(dataset, preset, store, Path(tmp) / "out", workers=1)
        reused_wall = time.perf_counter() - start

    runs = result["runs"]["count"]
    process = result["engine"]["process_wall_time_s"]
    loop = result["engine"]["loop_time_s"]
    tool = wall - process
    print(
        f"preset {preset.name}: {runs} LIGGGHTS runs, calibrated e = "
        f"{result['calibrated']['value']:.4f}"
    )
    print(f"  wall time of the calibration        {wall:8.2f} s")
    print(f"  sum of LIGGGHTS process wall times  {process:8.2f} s")
    print(f"  sum of LIGGGHTS loop times          {loop:8.2f} s")
    print(
        f"  LIGGGHTS start-up (process - loop)  {process - loop:8.2f} s "
        f"({(process - loop) / runs:.2f} s per run)"
    )
    print(
        f"  tool's own time (wall - process)    {tool:8.2f} s = {100 * tool / process:.1f} % "
        f"of LIGGGHTS process time, {100 * tool / loop:.1f} % of loop time"
    )
    print(f"  overhead against loop time          {100 * (wall - loop) / loop:8.1f} %")
    print(f"  rerun with every run reused         {reused_wall:8.2f} s")


if __name__ == "__main__":
    main()
