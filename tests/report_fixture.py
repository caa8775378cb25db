"""A calibration folder for the report tests, copied from tests/fixtures/report."""

from __future__ import annotations

import shutil
from pathlib import Path

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "report"


def calibration_dir(root: Path, name: str = "dutch15", drop: tuple[str, ...] = ()) -> Path:
    """A copy of the fixture at ``root/name`` without the stage folders in ``drop``."""
    target = Path(root) / name
    shutil.copytree(FIXTURE, target, ignore=shutil.ignore_patterns("README.md"))
    for stage in drop:
        shutil.rmtree(target / stage)
    return target


def pngs(folder: Path) -> list[Path]:
    return sorted(Path(folder).glob("*/*.png"))
