"""Speed-up of 2 workers over 1 on 8 smoke drop runs, per backend, and the executor's overhead.

Each timing runs 8 drop runs of the bundled dataset's specimen at the smoke preset, with
8 distinct restitutions (no run is reused), into a fresh temporary run store:

- serial: one run at a time in this process (``--workers 1``);
- threads: 2 threads, each waiting on its own LIGGGHTS process;
- local Dask: a ``LocalCluster`` of 2 single-threaded worker processes, timed with its
  start-up (as a command pays it) and without (as every later batch of the command).

The per-task overhead is the time per trivial task through each backend, and the time
per run of a batch whose 8 runs are all finished (read from the store, no task).
Each timing is the best of ``--repeat`` batches (this machine's timings scatter by about
10 %). Prints the figures; asserts nothing. The issue's goal: a speed-up of at least 1.8.

    python benchmarks/executor.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from potatodem.campaign import RunStore, execute
from potatodem.datasets import load_dataset
from potatodem.executor import ExecutorConfig, configure
from potatodem.experiments import drop
from potatodem.materials import card_from_dataset
from potatodem.presets import get_preset
from potatodem.workflows.common import clump_for_specimen

N_RUNS = 8
TRIVIAL_TASKS = 200


def drop_batch(dataset, preset, restitutions, height_m: float = 0.35) -> list:
    """Drop specs of the dataset's drop specimen, friction off, one per restitution."""
    card = card_from_dataset(dataset)
    for prop in ("friction", "rolling_friction"):
        card = card.with_pair(prop, "potato", "steel", 0.0)
    clump, info = clump_for_specimen(dataset, dataset.get("tests.drop.specimen"), preset)
    shape = drop.DropGeometry.of(clump, np.array(info["com_clump_frame_mm"]) / 1000)
    return [
        drop.drop_spec(
            card.with_pair("restitution", "potato", "steel", float(e)),
            clump,
            height_m,
            preset,
            label=f"drop {height_m * 1000:.0f} mm, e = {e:.4f}",
            geometry_=shape,
        )
        for e in restitutions
    ]


def timed_batch(specs, config: ExecutorConfig, warm: bool = False) -> float:
    """Wall time of one batch into a fresh store; ``warm``: start the backend first."""
    with tempfile.TemporaryDirectory() as tmp, configure(config) as executor:
        if warm:
            executor.client()
        start = time.perf_counter()
        outcomes = execute(RunStore(Path(tmp)), specs)
        wall = time.perf_counter() - start
    assert not any(o.reused for o in outcomes)
    return wall


def _nothing(i: int) -> int:
    return i


def overhead_per_task(config: ExecutorConfig, backend: str) -> float:
    with configure(config) as executor:
        list(executor.map(_nothing, [(i,) for i in range(8)], backend))  # start, warm up
        start = time.perf_counter()
        list(executor.map(_nothing, [(i,) for i in range(TRIVIAL_TASKS)], backend))
        return (time.perf_counter() - start) / TRIVIAL_TASKS


def reuse_per_run(specs) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(Path(tmp))
        with configure(workers=2, cluster="threads"):
            execute(store, specs)
            start = time.perf_counter()
            again = execute(store, specs)
            wall = time.perf_counter() - start
    assert all(o.reused for o in again)
    return wall / len(specs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--dataset", default="dutch15")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    preset = get_preset(args.preset)
    batches = iter(np.linspace(0.55, 0.85, (4 * args.repeat + 2) * N_RUNS).reshape(-1, N_RUNS))

    def fresh():  # distinct restitutions for every timing: no run is ever reused
        return drop_batch(dataset, preset, next(batches))

    def best(config: ExecutorConfig, warm: bool = False) -> float:
        return min(timed_batch(fresh(), config, warm) for _ in range(args.repeat))

    timed_batch(fresh(), ExecutorConfig(workers=1))  # warm caches (clump, LIGGGHTS pages)
    serial = best(ExecutorConfig(workers=1))
    threads = best(ExecutorConfig(workers=2, cluster="threads"))
    dask_cold = best(ExecutorConfig(workers=2, cluster="local"))
    dask_warm = best(ExecutorConfig(workers=2, cluster="local"), warm=True)

    print(
        f"{N_RUNS} drop runs at the {preset.name} preset, distinct restitutions, fresh stores, "
        f"best of {args.repeat}"
    )
    print(f"  1 worker (this process)             {serial:7.2f} s  ({serial / N_RUNS:.2f} s/run)")
    print(
        f"  2 threads                           {threads:7.2f} s  speed-up {serial / threads:.2f}"
    )
    print(
        f"  local Dask, 2 workers, with start-up {dask_cold:6.2f} s  "
        f"speed-up {serial / dask_cold:.2f}"
    )
    print(
        f"  local Dask, 2 workers, started       {dask_warm:6.2f} s  "
        f"speed-up {serial / dask_warm:.2f}"
    )
    print(f"  local Dask start-up (in the batch)   {dask_cold - dask_warm:6.2f} s")
    print("per-task overhead of the executor")
    threads_task = overhead_per_task(ExecutorConfig(workers=2, cluster="threads"), "threads")
    dask_task = overhead_per_task(ExecutorConfig(workers=2, cluster="local"), "dask")
    print(f"  trivial task, 2 threads             {threads_task * 1e3:8.3f} ms")
    print(f"  trivial task, local Dask            {dask_task * 1e3:8.3f} ms")
    print(f"  finished run found in the store     {reuse_per_run(fresh()) * 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
