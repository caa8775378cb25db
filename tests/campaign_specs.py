"""Tiny LIGGGHTS runs for the executor tests, importable by Dask workers and subprocesses.

``python tests/campaign_specs.py STORE VALUE...`` runs one campaign of value runs (each
sleeps ``--sleep-s`` inside LIGGGHTS) and prints the outcomes as JSON: what two processes
sharing a store each did.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from potatodem.campaign import CampaignError, RunSpec, RunStore, execute
from potatodem.executor import configure

# an empty 1 m box, no periodic walls
BOX = """\
units si
atom_style sphere
atom_modify map array sort 0 0
boundary f f f
region domain block 0 1 0 1 0 1 units box
create_box 1 domain
"""
VALUE_DECK = (
    BOX
    + """\
{sleep}
variable a equal {value}
print "value ${{a}}" file out.txt
"""
)
FAILING_DECK = "units si\nbogus_command 1\n"
# two spheres; one flies out of the box: LIGGGHTS loses it (and, told to, goes on)
LOSING_DECK = (
    BOX
    + """\
create_atoms 1 single 0.5 0.5 0.5 units box
create_atoms 1 single 0.2 0.5 0.5 units box
set atom 1 vx 100.0
set group all diameter 0.01 density 1000
fix move all nve/sphere
timestep 1e-3
thermo_style custom step atoms cpu
thermo 5
thermo_modify lost ignore norm no
print "value 1" file out.txt
run 20
"""
)


def read_value(run_dir: Path) -> dict:
    """The extractor: the value the deck printed into ``out.txt``."""
    word, value = (Path(run_dir) / "out.txt").read_text().split()
    if word != "value":
        raise ValueError(f"unexpected out.txt in {run_dir}")
    return {"a": float(value)}


def value_spec(value: float, sleep_s: float = 0.0, **changes) -> RunSpec:
    """A run that prints ``value`` (after sleeping ``sleep_s`` inside LIGGGHTS)."""
    sleep = f"shell sleep {sleep_s:g}" if sleep_s else ""
    fields = dict(
        label=f"value {value:g}",
        deck=VALUE_DECK.format(value=value, sleep=sleep),
        extract=read_value,
        extractor="value/1",
        parameters={"value": value},
    )
    fields.update(changes)
    return RunSpec(**fields)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("store", type=Path)
    parser.add_argument("values", type=float, nargs="+")
    parser.add_argument("--sleep-s", type=float, default=0.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cluster", default="threads")
    args = parser.parse_args()
    specs = [value_spec(v, args.sleep_s) for v in args.values]
    with configure(workers=args.workers, cluster=args.cluster):
        try:
            outcomes = execute(RunStore(args.store), specs)
        except CampaignError as exc:
            print(str(exc), file=sys.stderr)
            sys.exit(2)
    print(
        json.dumps(
            [{"key": o.run_dir.name, "reused": o.reused, "result": o.result} for o in outcomes]
        )
    )


if __name__ == "__main__":
    main()
