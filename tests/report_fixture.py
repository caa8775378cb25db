"""A calibration folder for the report tests, copied from tests/fixtures/report."""

from __future__ import annotations

import shutil
from pathlib import Path

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "report"
# the report's parts, and its stage sections (their id), in the order of the workflow
PARTS = [
    "1. Dataset",
    "2. Particle models",
    "3. Calibrations",
    "4. Validation on the vibratory hopper",
    "5. Diagnosis",
    "6. Material card and provenance",
]
SECTIONS = [
    "dataset",
    "intrinsic",
    "assumptions",
    "shapes",
    "restitution-tuber-steel",
    "restitution-tuber-tuber",
    "friction-sliding",
    "friction-rolling",
    "repose-doe",
    "validate-hopper",
    "diagnose",
    "material-card",
    "calibrated-values",
    "provenance",
]


def calibration_dir(root: Path, name: str = "dutch15", drop: tuple[str, ...] = ()) -> Path:
    """A copy of the fixture at ``root/name`` without the stage folders in ``drop``."""
    target = Path(root) / name
    shutil.copytree(FIXTURE, target, ignore=shutil.ignore_patterns("README.md"))
    for stage in drop:
        shutil.rmtree(target / stage)
    return target


def pngs(folder: Path) -> list[Path]:
    return sorted(Path(folder).glob("*/*.png"))
