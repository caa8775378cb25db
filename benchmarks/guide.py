"""Wall time and LIGGGHTS loop time of the tuber–tuber (pendulum as a guide) calibration.

Runs the calibration on the bundled dataset into a fresh run store for each preset, one
LIGGGHTS process at a time (so the serial sums compare with the wall time). Prints the
figures; asserts nothing.

    python benchmarks/guide.py                 # smoke and quick
    python benchmarks/guide.py --preset quick
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.presets import get_preset
from potatodem.workflows.guide import calibrate_tuber_tuber


def bench(dataset, preset_name: str) -> None:
    preset = get_preset(preset_name)
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(Path(tmp) / "runs")
        start = time.perf_counter()
        result = calibrate_tuber_tuber(dataset, preset, store, Path(tmp) / "out", workers=1)
        wall = time.perf_counter() - start
    runs = result["runs"]["count"]
    loop = result["engine"]["loop_time_s"]
    process = result["engine"]["process_wall_time_s"]
    cal = result["calibrated"]
    in_fit = len(result["sweep"]["points"])
    print(
        f"preset {preset.name}: {runs} LIGGGHTS runs ({in_fit} in the fit), e joint "
        f"{cal['joint']['value']:.4f}, H1 only {cal['h1_only']['value']:.4f}, "
        f"H2 only {cal['h2_only']['value']:.4f}"
    )
    print(f"  wall time of the calibration        {wall:8.2f} s")
    print(
        f"  sum of LIGGGHTS process wall times  {process:8.2f} s ({process / runs:.2f} s per run)"
    )
    print(f"  sum of LIGGGHTS loop times          {loop:8.2f} s ({loop / runs:.2f} s per run)")
    print(f"  LIGGGHTS start-up (process - loop)  {process - loop:8.2f} s")
    print(f"  tool's own time (wall - process)    {wall - process:8.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", action="append", help="preset(s) [default: smoke, quick]")
    parser.add_argument("--dataset", default="dutch15")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    for name in args.preset or ["smoke", "quick"]:
        bench(dataset, name)


if __name__ == "__main__":
    main()
