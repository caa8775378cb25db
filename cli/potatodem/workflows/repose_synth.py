"""Planted bulk truths: a repose recording made by LIGGGHTS piles at a known (X5, X6).

``potatodem synth bulk-…`` runs ``piles`` repose piles of the source dataset's mix at the
case's tuber-tuber static and rolling friction (X5, X6; the other four factors at the
source's contact values, or the ones given) with their own seeds, and writes a dataset in
which every pile is a row of the repose recording: its angle, collapse time, heap height
and run-out, as a laboratory would record ten heaps. The truth goes to ``answer.json``
beside it, not into the dataset: its contact table keeps the source's X5 and X6, and its
other contact values are the ones the piles ran at, so a calibration of the copy starts
from what made it. The pile-to-pile scatter is the piles' own; no noise is added.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from potatodem.campaign import RunStore, write_json_atomic, write_text_atomic
from potatodem.errors import PotatodemError
from potatodem.workflows.repose import (
    ANGLE_COLUMN,
    HEAP_RESPONSES,
    ReposeCampaign,
    ReposeRig,
    base_values,
    factor_keys,
    factor_ranges,
)

BULK_SEED = 6000  # the planted piles' seeds: BULK_SEED + seed * piles + k


@dataclass(frozen=True)
class BulkCase:
    """Ten heaps at one planted pair of inter-tuber friction coefficients."""

    id: str
    truth: dict
    piles: int = 10  # the study's n
    note: str = ""
    test = "repose"


BULK_CASES = {
    case.id: case
    for case in (
        BulkCase("bulk-low-friction", {"X5": 0.40, "X6": 0.03}, note="low static friction"),
        BulkCase("bulk-high-rolling", {"X5": 0.55, "X6": 0.075}, note="high rolling friction"),
        BulkCase("bulk-high-friction", {"X5": 0.65, "X6": 0.045}, note="high static friction"),
    )
}


def describe(case: BulkCase) -> str:
    truth = ", ".join(f"{k}={v:g}" for k, v in case.truth.items())
    return (
        f"{case.id}: planted {truth}; {case.piles} LIGGGHTS heaps, each a row of angle, "
        f"collapse time, height and run-out; {case.note}"
    )


def _set_contact(toml: str, key: str, value: float) -> str:
    pattern = re.compile(rf"(?m)^{re.escape(key)}\s*=\s*[^#\n]*")
    if not pattern.search(toml):
        raise PotatodemError(f"the source dataset has no contact.{key} to set")
    return pattern.sub(f"{key} = {value:.6g}", toml, count=1)


def generate_bulk(
    case: BulkCase,
    dataset,
    preset,
    store: RunStore,
    out_dir: Path,
    seed: int = 0,
    values: dict[str, float] | None = None,
    workers: int = 1,
    report: Callable[[str], None] = lambda line: None,
) -> tuple[Path, dict]:
    """Run the case's piles and write ``out_dir/dataset`` and ``out_dir/answer.json``.

    ``values``: the other factors' values (default: the source's contact table).
    """
    if "repose" not in dataset.recordings:
        raise PotatodemError(
            f"synth {case.id}: dataset '{dataset.name}' has no repose test to plant heaps in "
            "(a [tests.repose] table with its recording, cylinder and factor_ranges)"
        )
    factor_ranges(dataset)  # the copy must be calibratable: refused here, before any pile
    base, _ = base_values(dataset, None)
    base.update(values or {})
    point = {**base, **case.truth}
    rig = ReposeRig.from_dataset(dataset, preset, point)
    campaign = ReposeCampaign(store, rig, workers, report)
    seeds = [BULK_SEED + seed * case.piles + k for k in range(case.piles)]
    campaign.angles([point] * case.piles, seeds, "planted")
    out_dir = Path(out_dir)
    folder = out_dir / "dataset"
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(dataset.root, folder, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    columns = [ANGLE_COLUMN, *HEAP_RESPONSES]
    fields = ["angle_deg", *(f for f, _ in HEAP_RESPONSES.values())]
    lines = [
        f"# Planted bulk truth {case.id}: {case.piles} LIGGGHTS heaps ({preset.name} preset),",
        "# a row per heap; the planted pair is in ../answer.json.",
        ",".join(columns),
    ]
    for row in campaign.log:
        lines.append(",".join(f"{float(row[f]):.6g}" for f in fields))
    write_text_atomic(folder / "recordings" / "repose.csv", "\n".join(lines) + "\n")
    toml = (folder / "dataset.toml").read_text()
    toml = re.sub(r'(?m)^name = "[^"]*"', f'name = "synth-{case.id}"', toml, count=1)
    keys = factor_keys(dataset)
    for name in ("X1", "X2", "X3", "X4"):
        toml = _set_contact(toml, keys[name][0].removeprefix("contact."), point[name])
    toml = re.sub(
        r"(?m)^held_tuber_steel_friction\s*=\s*[^#\n]*",
        f"held_tuber_steel_friction = {point['X2']:.6g}",
        toml,
        count=1,
    )
    write_text_atomic(folder / "dataset.toml", toml)
    answer = {
        "case": case.id,
        "test": "repose",
        "truth": dict(case.truth),
        "other_factors": {n: point[n] for n in ("X1", "X2", "X3", "X4")},
        "preset": preset.name,
        "piles": [
            {"seed": r["seed"], "run": r["run"], **{f: r[f] for f in fields}} for r in campaign.log
        ],
        "seed": seed,
    }
    write_json_atomic(out_dir / "answer.json", answer)
    return folder, answer
