"""A built wheel carries its templates, meshes and bundled dataset."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return next(out.glob("potatodem-*.whl"))


def test_the_wheel_contains_decks_meshes_and_the_dataset(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "potatodem/templates/drop.in.j2" in names
    assert "potatodem/templates/partials/materials.j2" in names
    assert "potatodem/meshes/plate_400mm.stl" in names
    assert "potatodem/calibrations/dutch15/dataset.toml" in names
    assert "potatodem/calibrations/dutch15/recordings/drop.csv" in names
    assert any(n.endswith("entry_points.txt") for n in names)


def test_the_installed_package_finds_its_data_from_any_directory(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target)}
    probe = (
        "import potatodem, potatodem.resources as r, potatodem.engine as e;"
        "print(potatodem.__file__); print(r.templates_dir()); print(r.calibrations_dir());"
        "print(len(e.render('partials/contact.j2', {'time_step_s': 1e-4})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    assert all(line.startswith(str(target)) for line in out[:3]), out
    assert int(out[3]) > 0
    listed = subprocess.run(
        [sys.executable, "-m", "potatodem", "datasets"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert listed.startswith("dutch15") and str(target) in listed
