"""The vibratory hopper in real LIGGGHTS runs (small bowl, few clumps): the bowl moves with
the amplitudes set, in phase; a run completes; the validation writes its outputs and
resumes."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.experiments import hopper
from potatodem.materials import card_from_dataset
from potatodem.presets import get_preset
from potatodem.workflows import hopper as workflow

VERTEX = re.compile(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


def vertices(stl_text: str) -> np.ndarray:
    return np.array([[float(x) for x in m] for m in VERTEX.findall(stl_text)])


def harmonic_fit(t, y, omega):
    """Least squares y = c + a sin(wt) + b cos(wt): amplitude, phase (rad), offset."""
    design = np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t)])
    (c, a, b), *_ = np.linalg.lstsq(design, y, rcond=None)
    return math.hypot(a, b), math.atan2(b, a), c


@pytest.mark.liggghts
@pytest.mark.parametrize("lag_deg", [0.0, 30.0])
def test_the_bowl_moves_with_the_set_amplitudes_in_phase_and_the_run_completes(tmp_path, lag_deg):
    """In phase (riggle), or with the torsion lagging by ``lag_deg`` (vibrot)."""
    dataset = load_dataset("dutch15")
    preset = get_preset("smoke")
    rig = hopper.HopperRig.from_dataset(dataset, preset)
    mix = workflow.hopper_mix(dataset, preset)
    z0 = 0.4e-3
    phi0_deg = rig.torsion_deg(z0)  # the springs: z0 = r_A phi0 tan(phi_A)
    spec = hopper.hopper_spec(
        card_from_dataset(dataset),
        mix,
        rig,
        preset,
        z0,
        2,
        0.25,
        "hopper smoke",
        mesh_dump_every_s=0.0025,
        phase_lag_deg=lag_deg,
    )
    assert ("mesh bowl vibrot" in spec.deck) == bool(lag_deg)
    assert ("mesh bowl riggle" in spec.deck) != bool(lag_deg)
    outcome = RunStore(tmp_path / "runs").run(spec)
    obs = outcome.result["observables"]
    # the run completes: loaded, settled, vibrated for its time, read back
    assert obs["n_loaded"] == 2 and obs["n_lost"] == 0
    assert obs["vibrated_s"] == pytest.approx(0.25, abs=0.01)
    assert obs["n_passed"] == 0 and obs["discharge_time_s"] is None and not obs["complete"]

    run = outcome.run_dir
    dt = spec.parameters["time_step_s"]
    start = float(
        re.search(r"^PHASE vibrate (\S+)", (run / "log.liggghts").read_text(), re.M).group(1)
    )
    original = vertices(spec.inputs["bowl.stl"])
    far = np.hypot(original[:, 0], original[:, 1]) > 0.05
    taus, lifts, turns = [], [], []
    for path in run.glob("mesh_*.stl"):
        moved = vertices(path.read_text())
        assert moved.shape == original.shape  # the whole bowl, in the same order
        tau = int(path.stem.split("_")[1]) * dt - start
        taus.append(tau)
        lifts.append(float(np.mean(moved[:, 2] - original[:, 2])))
        turn = np.arctan2(moved[far, 1], moved[far, 0]) - np.arctan2(
            original[far, 1], original[far, 0]
        )
        turns.append(float(np.mean((turn + np.pi) % (2 * np.pi) - np.pi)))
        # a rigid motion: every vertex keeps its distance from the axis
        assert np.allclose(
            np.hypot(moved[:, 0], moved[:, 1]), np.hypot(original[:, 0], original[:, 1]), atol=3e-6
        )
    taus = np.array(taus)
    assert len(taus) >= 80 and taus.min() == pytest.approx(0.0, abs=dt)
    omega = 2.0 * math.pi * rig.frequency_hz
    z_amp, z_phase, z_offset = harmonic_fit(taus, np.array(lifts), omega)
    phi_amp, phi_phase, _ = harmonic_fit(taus, np.array(turns), omega)
    assert z_amp == pytest.approx(z0, rel=0.01)
    assert math.degrees(phi_amp) == pytest.approx(phi0_deg, rel=0.01)
    # both starting upward and right-handed about +z (the track's rising sense), the
    # torsion lagging by the lag set: phi0 sin(w t - lag)
    assert abs(z_phase) < 0.05
    assert phi_phase - z_phase == pytest.approx(-math.radians(lag_deg), abs=0.01)
    assert abs(z_offset) < 0.05 * z0  # LIGGGHTS's explicit mesh update: offset ~ z0 w dt / 2


@pytest.mark.liggghts
def test_validate_hopper_writes_its_comparison_and_resumes(tmp_path):
    from test_cli import potatodem

    args = (
        "validate",
        "hopper",
        "--preset",
        "smoke",
        "--voltages",
        "170",
        "--tubers",
        "2",
        "--out",
        str(tmp_path / "out"),
        "--runs",
        str(tmp_path / "runs"),
        "--workers",
        "1",
    )
    first = potatodem(*args)
    assert first.returncode == 0, first.stderr
    assert "cost at most" in first.stderr and "per simulated second" in first.stderr
    assert "nothing to compare yet" in first.stdout
    folder = tmp_path / "out" / "validate-hopper"
    for name in (
        "result.json",
        "discharge-vs-voltage.png",
        "mass-flow-vs-voltage.png",
        "cumulative-mass.png",
    ):
        assert (folder / name).is_file(), name
    result = json.loads((folder / "result.json").read_text())
    entry = result["per_voltage"][0]
    assert entry["voltage_v"] == 170 and entry["z0_mm"] == pytest.approx(0.3995)
    seed = entry["discharge"]["simulated"]["per_seed"][0]
    assert seed["n_loaded"] == 2 and seed["complete"]  # both tubers climbed and left
    assert (
        entry["discharge"]["measured"] is None
        and entry["discharge"]["relative_error_percent"] is None
    )
    assert any("placeholder" in a for a in result["assumptions"])
    assert result["provenance"]["runs"]["count"] == 1 and result["cost"]["loop_time_s"] > 0
    again = potatodem(*args)
    assert again.returncode == 0, again.stderr
    assert json.loads((folder / "result.json").read_text())["provenance"]["runs"]["reused"] == 1
    assert "nothing to run" in again.stderr

    # with measured values (stopwatch rows) the same runs are compared, not rerun
    from test_cli import copy_dataset

    data = copy_dataset(tmp_path)
    (data / "recordings" / "hopper.csv").write_text(
        "# stopwatch readings\nvoltage_v,test,tubers,discharge_time_s,mass_kg\n"
        "170,discharge,2,20.0,\n170,discharge,2,22.0,\n170,mass_flow,2,20.0,0.040\n"
    )
    toml = data / "dataset.toml"
    toml.write_text(
        toml.read_text().replace(
            'status = "template"\n', 'status = "measured"\noptional_columns = ["mass_kg"]\n', 1
        )
    )
    compared = potatodem(*args, "--dataset", str(data))
    assert compared.returncode == 0, compared.stderr
    result = json.loads((folder / "result.json").read_text())
    assert result["provenance"]["runs"]["reused"] == 1
    d = result["per_voltage"][0]["discharge"]
    simulated = d["simulated"]["mean"]
    assert d["measured"]["mean"] == pytest.approx(21.0) and d["measured"]["n"] == 2
    assert d["relative_error_percent"] == pytest.approx(100 * abs(simulated - 21.0) / 21.0)
    assert result["comparison"]["mean_relative_error_percent"]["discharge"] == pytest.approx(
        d["relative_error_percent"]
    )
    f = result["per_voltage"][0]["mass_flow"]
    assert f["measured"]["mean"] == pytest.approx(0.002)  # 40 g in 20 s
    # compared like with like: the stopwatch's whole load over the whole discharge
    run = json.loads((tmp_path / "runs" / seed["run"] / "result.json").read_text())
    obs = run["observables"]
    assert f["simulated"]["mean"] == pytest.approx(
        obs["load_kg"] / obs["discharge_time_s"], rel=0.01
    )
    assert f["simulated"]["mean"] != pytest.approx(obs["mass_flow_kg_s"], rel=1e-6)
    assert "mean relative error, discharge time" in compared.stdout
