"""The command line as a user meets it: one-line errors, exit code 2, resumable campaigns."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from potatodem.datasets import bundled_root

BUNDLED = bundled_root() / "dutch15"


def potatodem(*args, env=None, cwd=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "potatodem", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        cwd=cwd,
        timeout=timeout,
    )


def copy_dataset(tmp_path: Path) -> Path:
    target = tmp_path / "mydata"
    shutil.copytree(BUNDLED, target)
    return target


def assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0]


def test_the_bundled_dataset_checks_clean():
    proc = potatodem("check", "dutch15")
    assert proc.returncode == 0, proc.stderr
    assert "valid" in proc.stdout and "drop" in proc.stdout


def test_a_malformed_rebound_cell_names_file_line_and_column(tmp_path):
    data = copy_dataset(tmp_path)
    csv = data / "recordings" / "drop.csv"
    text = csv.read_text().replace("350,175,4.8,5", "350,17S,4.8,5")
    csv.write_text(text)
    line = text.splitlines().index("350,17S,4.8,5") + 1
    for args in (("check", str(data)), ("calibrate", "restitution", "--dataset", str(data))):
        proc = potatodem(*args)
        assert_one_line_error(proc, "drop.csv", f"line {line}", "rebound_height_mm_mean")


def test_an_unknown_dataset_lists_the_bundled_ones():
    proc = potatodem("calibrate", "restitution", "--dataset", "no-such-dataset")
    assert_one_line_error(proc, "dutch15")


def calibrate_with_shell_command(tmp_path, key: str, value: str, victim: Path):
    """Calibrate a copy of the bundled dataset whose ``key = value`` carries a shell command."""
    data = copy_dataset(tmp_path)
    toml = data / "dataset.toml"
    toml.write_text(
        toml.read_text().replace(f'{key} = "{value}"', f'{key} = "{value}\\nshell touch {victim}"')
    )
    return potatodem(
        "calibrate",
        "restitution",
        "--dataset",
        str(data),
        "--preset",
        "smoke",
        "--runs",
        str(tmp_path / "runs"),
        "--out",
        str(tmp_path / "out"),
    )


def test_a_dataset_name_carrying_a_shell_command_never_reaches_liggghts(tmp_path):
    victim = tmp_path / "pwned"
    proc = calibrate_with_shell_command(tmp_path, "name", "dutch15", victim)
    assert_one_line_error(proc, "name")
    assert not victim.exists()


def test_a_specimen_name_carrying_a_shell_command_is_refused(tmp_path):
    victim = tmp_path / "pwned2"
    proc = calibrate_with_shell_command(tmp_path, "specimen", "single_cut_normal", victim)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not victim.exists()


def test_a_missing_liggghts_binary_says_how_to_install_it(tmp_path):
    proc = potatodem(
        "calibrate",
        "restitution",
        "--preset",
        "smoke",
        "--runs",
        str(tmp_path / "runs"),
        "--out",
        str(tmp_path / "out"),
        env={"POTATODEM_LIGGGHTS": "liggghts-not-installed"},
    )
    assert_one_line_error(proc, "apt-get install liggghts")


def test_a_time_step_above_30_percent_of_rayleigh_is_refused():
    from helpers import study_card
    from potatodem.errors import PotatodemError

    with pytest.raises(PotatodemError, match="30%"):
        study_card().time_step(0.005, 0.35)


@pytest.mark.liggghts
def test_smoke_calibration_end_to_end_then_everything_is_reused(tmp_path):
    args = (
        "calibrate",
        "restitution",
        "--preset",
        "smoke",
        "--json",
        "--quiet",
        "--runs",
        str(tmp_path / "runs"),
        "--out",
        str(tmp_path / "out"),
    )
    first = potatodem(*args)
    assert first.returncode == 0, first.stderr
    result = json.loads(first.stdout)
    cal = result["calibrated"]
    assert cal["interval_measured_sd"][0] < cal["value"] < cal["interval_measured_sd"][1]
    assert result["fit"]["r2"] > 0.99
    assert result["confirmation"]["simulated_rebound_mm"] == pytest.approx(175.0, abs=4.8)
    # a LIGGGHTS clump needs a higher pair coefficient than the study's EDEM 0.707
    assert cal["value"] > result["study"]["value"]
    for key in ("result", "include", "plot"):
        assert Path(result["files"][key]).stat().st_size > 0
    include = Path(result["files"]["include"]).read_text()
    assert "coefficientRestitution peratomtypepair 3" in include
    assert f"{cal['value']:.4f}" in include

    again = potatodem(*args)
    assert again.returncode == 0, again.stderr
    repeat = json.loads(again.stdout)
    assert repeat["runs"]["reused"] == repeat["runs"]["count"]
    assert repeat["calibrated"]["value"] == cal["value"]


@pytest.mark.liggghts
def test_a_campaign_killed_midway_redoes_only_unfinished_runs(tmp_path):
    """Killed with kill -9 in the middle of a batch (the runs share one LIGGGHTS process):
    every run the batch finished is filed and reused."""
    runs = tmp_path / "runs"
    args = [
        "calibrate",
        "restitution",
        "--preset",
        "smoke",
        "--json",
        "--quiet",
        "--workers",
        "1",
        "--batch",
        "16",
        "--runs",
        str(runs),
        "--out",
        str(tmp_path / "out"),
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "potatodem", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while len(list(runs.glob("*/result.json"))) < 3 and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.parent.name for p in runs.glob("*/result.json")}
    assert len(finished) >= 3
    filed = {key: (runs / key / "result.json").stat().st_mtime_ns for key in finished}

    resumed = potatodem(*args)
    assert resumed.returncode == 0, resumed.stderr
    result = json.loads(resumed.stdout)
    assert result["runs"]["reused"] >= len(finished)
    assert set(result["runs"]["hashes"]) >= finished
    assert len(finished) < result["runs"]["count"]  # it was killed before the end
    for key, stamp in filed.items():  # a filed run was not redone
        assert (runs / key / "result.json").stat().st_mtime_ns == stamp
    fresh = potatodem(
        *args[:-4], "--runs", str(tmp_path / "runs2"), "--out", str(tmp_path / "out2")
    )
    assert json.loads(fresh.stdout)["calibrated"]["value"] == result["calibrated"]["value"]


def test_measure_prints_the_intrinsic_table_of_the_bundled_dataset(tmp_path):
    proc = potatodem("measure", "dutch15", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "1200.0" in proc.stdout and "83.83" in proc.stdout
    assert (tmp_path / "intrinsic" / "intrinsic.toml").is_file()


def test_a_negative_specimen_size_is_one_line_naming_the_cell(tmp_path):
    data = copy_dataset(tmp_path)
    csv = data / "recordings" / "specimens.csv"
    lines = csv.read_text().splitlines()
    row = next(
        i
        for i, line in enumerate(lines)
        if line and not line.startswith("#") and not line.startswith("specimen_id")
    )
    cells = lines[row].split(",")
    header = next(line for line in lines if line.startswith("specimen_id")).split(",")
    cells[header.index("width_mm")] = "-" + cells[header.index("width_mm")]
    lines[row] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")
    proc = potatodem("measure", str(data), "--out", str(tmp_path / "out"))
    assert_one_line_error(proc, "specimens.csv", f"line {row + 1}", "width_mm")


def test_shapes_build_writes_eight_clump_files_meeting_the_error_goal(tmp_path):
    proc = potatodem(
        "shapes", "build", "--preset", "quick", "--json", "--out", str(tmp_path), timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert len(result["clumps"]) == 8
    for row in result["clumps"]:
        assert row["meets_2_percent"], row
        text = Path(row["file"]).read_text().splitlines()
        data = [line.split() for line in text if not line.startswith("#")]
        assert len(data) == row["n_spheres"]
        assert sum(cells[4] == "3" for cells in data) == row["n_cut_face_spheres"] > 0
