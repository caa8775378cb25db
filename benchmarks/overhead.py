"""Where the time of a restitution calibration goes: the tool, LIGGGHTS start-up, the loop.

Runs the tuber–steel calibration on the bundled dataset into a fresh run store, one
LIGGGHTS process at a time (so the serial sums are comparable with the wall time), then
once more with every run reused. ``--batch 1`` starts a LIGGGHTS process per run (the
old way); the default lets a campaign's runs share processes. Prints the figures;
asserts nothing.

    python benchmarks/overhead.py --preset quick
    python benchmarks/overhead.py --preset quick --batch 1
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

from potatodem import engine
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.executor import DEFAULT_BATCH, ExecutorConfig, configure
from potatodem.presets import get_preset
from potatodem.workflows.restitution import calibrate_tuber_steel


class CountingPopen(subprocess.Popen):
    """``subprocess.Popen`` that counts the LIGGGHTS processes it starts."""

    started = 0

    def __init__(self, args, *rest, **kwargs):
        if any("liggghts" in str(a) for a in args):
            CountingPopen.started += 1
        super().__init__(args, *rest, **kwargs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--batch", type=int, default=DEFAULT_BATCH)
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    engine.version()  # the one `liggghts -h` of the session, outside the figures
    engine.subprocess.Popen = CountingPopen
    with (
        tempfile.TemporaryDirectory() as tmp,
        configure(ExecutorConfig(workers=1, batch=args.batch)),
    ):
        store = RunStore(Path(tmp) / "runs")
        start = time.perf_counter()
        result = calibrate_tuber_steel(dataset, preset, store, Path(tmp) / "out", workers=1)
        wall = time.perf_counter() - start
        processes = CountingPopen.started
        start = time.perf_counter()
        calibrate_tuber_steel(dataset, preset, store, Path(tmp) / "out", workers=1)
        reused_wall = time.perf_counter() - start

    runs = result["runs"]["count"]
    spans = result["engine"]["process_wall_time_s"]  # each run's own span in LIGGGHTS
    loop = result["engine"]["loop_time_s"]
    outside = wall - spans
    print(
        f"preset {preset.name}, batch {args.batch}: {runs} LIGGGHTS runs in {processes} "
        f"processes, calibrated e = {result['calibrated']['value']:.4f}"
    )
    print(f"  wall time of the calibration        {wall:8.2f} s")
    print(f"  sum of the runs' LIGGGHTS times     {spans:8.2f} s")
    print(f"  sum of LIGGGHTS loop times          {loop:8.2f} s")
    print(
        f"  deck set-up in LIGGGHTS (run - loop){spans - loop:8.2f} s "
        f"({(spans - loop) / runs:.3f} s per run: template Monte Carlo, insertion, mesh)"
    )
    print(
        f"  outside the runs (wall - runs)      {outside:8.2f} s: the tool's own time and "
        f"{processes} process start-ups"
    )
    print(f"  overhead against loop time          {100 * (wall - loop) / loop:8.1f} %")
    print(f"  rerun with every run reused         {reused_wall:8.2f} s")


if __name__ == "__main__":
    main()
