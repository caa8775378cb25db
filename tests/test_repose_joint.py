"""The angle of repose with the heap's recorded measures: the joint region, the columns."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from potatodem.cli import main
from potatodem.datasets import bundled_root, load_dataset
from potatodem.errors import DatasetError
from potatodem.experiments.repose_angle import collapse_time, pile_shape
from potatodem.fitting import region
from potatodem.presets import get_preset
from potatodem.workflows import repose as workflow

ANGLE = "angle_of_repose_deg_mean,angle_of_repose_deg_sd,n"


def linear(a: float, b: float, c: float, se: float):
    def predict(points):
        points = np.asarray(points, dtype=float)
        return a + b * points[:, 0] + c * points[:, 1], np.full(len(points), se)

    return predict


def test_two_responses_of_different_gradients_fix_the_pair_with_the_fisher_widths():
    """Two linear responses with known noise: each factor's profile interval is the
    linearised 95 % half-width (1.96 sqrt of the inverse Fisher matrix's diagonal)."""
    box = {"X5": (0.3, 0.7), "X6": (0.01, 0.1)}
    truth = np.array([0.5, 0.05])
    angle = linear(10.0, 10.0, 100.0, 0.0)
    collapse = linear(1.0, 4.0, -5.0, 0.0)
    sd = {"angle": 0.5, "collapse": 0.05}
    targets = {
        "angle": (float(angle(truth[None])[0][0]), sd["angle"] ** 2),
        "collapse": (float(collapse(truth[None])[0][0]), sd["collapse"] ** 2),
    }
    joint = region.joint_region({"angle": angle, "collapse": collapse}, targets, box, n_grid=401)
    jac = np.array([[10.0, 100.0], [4.0, -5.0]]) / np.array([[sd["angle"]], [sd["collapse"]]])
    half = 1.96 * np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    for k, name in enumerate(("X5", "X6")):
        low, high = joint["intervals"][name]["interval"]
        assert low < truth[k] < high
        assert (high - low) / 2 == pytest.approx(half[k], rel=0.05)
        assert joint["intervals"][name]["determined"]
    assert joint["best"]["X5"] == pytest.approx(0.5, abs=0.002)
    assert joint["consistent"] and joint["best"]["chi2"] < 0.1
    # the angle alone: the same machinery leaves the pair open along its curve
    alone = region.joint_region({"angle": angle}, {"angle": targets["angle"]}, box, n_grid=201)
    assert not alone["intervals"]["X5"]["determined"]
    assert "does not determine X5" in " ".join(alone["words"])
    # a response no pair of the box reaches is said, not hidden
    far = {**targets, "collapse": (targets["collapse"][0] + 5.0, sd["collapse"] ** 2)}
    off = region.joint_region({"angle": angle, "collapse": collapse}, far, box)
    assert not off["consistent"] and "no pair of the box reproduces" in " ".join(off["words"])


def dataset_with(tmp_path: Path, header: str, row: str) -> Path:
    root = tmp_path / "dutch15"
    shutil.copytree(bundled_root() / "dutch15", root)
    (root / "recordings" / "repose.csv").write_text(f"# heap\n{header}\n{row}\n")
    return root


def test_a_repose_column_the_tool_does_not_read_is_refused_in_one_line(tmp_path):
    root = dataset_with(
        tmp_path, ANGLE + ",heap_hieght_mm_mean,heap_hieght_mm_sd", "26.7,,10,160,8"
    )
    result = CliRunner().invoke(main, ["check", str(root)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "repose.csv: line 2, column 'heap_hieght_mm_mean'" in result.output
    assert "reads no such column" in result.output and "collapse_time_s" in result.output


def test_a_heap_measure_without_its_sd_is_refused_naming_the_column(tmp_path):
    root = dataset_with(
        tmp_path, ANGLE + ",collapse_time_s_mean,collapse_time_s_sd", "26.7,,10,3.2,"
    )
    with pytest.raises(DatasetError, match="collapse_time_s needs its sd") as info:
        workflow.measured_heap(load_dataset(root))
    assert info.value.column == "collapse_time_s_sd" and info.value.line == 3


def test_a_row_per_pile_gives_the_heap_its_mean_sd_and_n(tmp_path):
    rows = "\n".join(f"{a},{c}" for a, c in [(26.0, 3.1), (27.0, 3.3), (27.1, 3.2)])
    root = dataset_with(tmp_path, "angle_of_repose_deg,collapse_time_s", rows)
    dataset = load_dataset(root)
    heap = workflow.measured_heap(dataset)
    assert heap["collapse_s"]["mean"] == pytest.approx(3.2)
    assert heap["collapse_s"]["sd"] == pytest.approx(0.1) and heap["collapse_s"]["n"] == 3
    assert workflow.measured_angle(dataset)[2] == 3


def angle_of(p: dict) -> float:
    return 12.0 + 30.0 * p["X5"] + 60.0 * p["X6"] + 4.0 * p["X2"] + p["X1"]


def collapse_of(p: dict) -> float:
    """Made up: the top falls later with more static friction, sooner with more rolling."""
    return 1.0 + 4.0 * p["X5"] - 8.0 * p["X6"]


@pytest.fixture
def heap_campaign(monkeypatch):
    def angles(self, points, seeds, stage):
        rng = np.random.default_rng(len(self.log))
        out = []
        for p, s in zip(points, seeds, strict=True):
            a = angle_of(p) + rng.normal(0.0, 0.05)
            c = collapse_of(p) + rng.normal(0.0, 0.01)
            row = {"stage": stage, **p, "seed": s, "angle_deg": a, "collapse_s": c}
            self.log.append({**row, "height_mm": np.nan, "runout_mm": np.nan, "run": "x"})
            out.append(a)
        return np.array(out)

    monkeypatch.setattr(workflow.ReposeCampaign, "angles", angles)
    monkeypatch.setattr(workflow, "run_provenance", lambda outcomes, store: {"runs": {}})
    monkeypatch.setattr(workflow.engine, "executable", lambda: "liggghts")


@pytest.mark.parametrize("route", ["doe", "sequential"])
def test_the_recorded_collapse_time_picks_the_pair_the_angle_leaves_open(
    heap_campaign, tmp_path, route
):
    """A planted pair on the angle's equivalence curve: the angle alone leaves the pair
    open; with the collapse time recorded, the card's pair is the planted one and both
    intervals cover it."""
    alone = workflow.calibrate_repose(
        load_dataset("dutch15"), get_preset("smoke"), None, tmp_path / "alone", route=route
    )
    curve = [p for line in alone["region"]["curve"] for p in line]
    middle = curve[len(curve) // 2]
    truth = {**alone["confirm"]["point"], "X5": middle["X5"], "X6": middle["X6"]}
    assert angle_of(truth) == pytest.approx(26.7, abs=0.3)
    root = dataset_with(
        tmp_path,
        ANGLE + ",collapse_time_s_mean,collapse_time_s_sd",
        f"26.7,0.5,10,{collapse_of(truth):.4f},0.05",
    )
    result = workflow.calibrate_repose(
        load_dataset(root), get_preset("smoke"), None, tmp_path / "joint", route=route
    )
    joint = result["joint"]
    assert joint["responses"] == ["angle_deg", "collapse_s"]
    for name in ("X5", "X6"):
        low, high = result["calibrated"][name]["interval"]
        assert low <= truth[name] <= high, (name, truth[name], low, high)
        assert result["calibrated"][name]["value"] == pytest.approx(
            truth[name], abs=0.15 * (joint["box"][name][1] - joint["box"][name][0])
        )
    assert result["calibrated"]["rule"] == workflow.joint_rule(result["target"]["heap"])
    assert "collapse_time_s" in result["calibrated"]["rule"]
    stored = json.loads((tmp_path / "joint" / "result.json").read_text())
    assert stored["joint"]["intervals"]["X5"]["determined"]
    assert any("together determine X5" in w for w in stored["region"]["words"])
    assert (tmp_path / "joint" / "region.png").stat().st_size > 5000
    if route == "doe":  # the report shows what the two determine together
        from html import unescape

        from potatodem.report import write_report
        from report_fixture import calibration_dir

        folder = calibration_dir(tmp_path / "report")
        (folder / "repose-doe" / "result.json").write_text(json.dumps(stored))
        html = unescape(write_report(folder).read_text(encoding="utf-8"))
        part = html[html.index("The angle with the heap's measures") :][:6000]
        assert "collapse_time_s" in part and "Determined together" in part
        assert "together determine X5" in part


@pytest.mark.liggghts
def test_a_real_piles_collapse_time_falls_inside_its_lift(tmp_path):
    """A smoke pile's heap measures, read from its run folder's records of the top."""
    out, runs = tmp_path / "out", tmp_path / "runs"
    args = ["repose", "run", "--preset", "smoke", "--out", str(out), "--runs", str(runs)]
    result = CliRunner().invoke(main, [*args, "--quiet", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output[result.output.index("{") :])
    pile = data["piles"][0]
    run_dir = runs / pile["run"]
    obs = json.loads((run_dir / "result.json").read_text())["observables"]
    times = obs["times_s"]
    # the top falls half way after the lift starts and before the heap has come to rest
    assert 0 < collapse_time(obs, run_dir) < times["pile_settled"] - times["lift_start"]
    shape = pile_shape(obs, run_dir)
    assert shape["collapse_s"] == pile["collapse_s"] == data["heap"]["collapse_time_s"]["mean"]
    assert 0 < shape["height_mm"] < 1e3 * obs["column_top_m"]
    assert shape["r50_mm"] < shape["r90_mm"] <= shape["runout_mm"] <= 1e3 * obs["pile_reach_m"]
    assert np.isnan(pile_shape(obs)["collapse_s"])  # no folder, no record of the top


@pytest.mark.liggghts
def test_a_planted_bulk_case_writes_a_row_per_heap_and_keeps_the_truth_out(tmp_path):
    """Two smoke heaps at a planted pair: the dataset holds a row per heap, read back as
    the angle and heap measures with their sd and n; the planted pair is only in the
    answer key, and the other factors are the ones the heaps ran at."""
    from potatodem.campaign import RunStore
    from potatodem.workflows import repose_synth

    case = repose_synth.BulkCase("bulk-test", {"X5": 0.6, "X6": 0.05}, piles=2)
    source = load_dataset("dutch15")
    folder, answer = repose_synth.generate_bulk(
        case,
        source,
        get_preset("smoke"),
        RunStore(tmp_path / "runs"),
        tmp_path / "case",
        values={"X1": 0.77, "X4": 0.84},
    )
    synthetic = load_dataset(folder)
    assert synthetic.recording("repose").grain == "replicate"
    angle, sd, n = workflow.measured_angle(synthetic)
    assert n == 2 and sd > 0
    assert angle == pytest.approx(np.mean([p["angle_deg"] for p in answer["piles"]]), abs=1e-3)
    heap = workflow.measured_heap(synthetic)
    assert set(heap) == {"collapse_s", "height_mm", "runout_mm"}
    assert all(rec["n"] == 2 and rec["sd"] > 0 for rec in heap.values())
    # the truth is in the answer key only; the rest of the card is what the heaps ran at
    assert answer["truth"] == {"X5": 0.6, "X6": 0.05}
    base, _ = workflow.base_values(synthetic, None)
    assert base["X5"] == source.get("contact.potato_potato_friction") != 0.6
    assert base["X1"] == 0.77 and base["X4"] == 0.84
    assert synthetic.get("tests.repose.held_tuber_steel_friction") == base["X2"]
    assert (tmp_path / "case" / "answer.json").is_file()


def test_a_planted_bulk_case_from_a_dataset_without_a_repose_test_is_one_line(tmp_path):
    result = CliRunner().invoke(
        main,
        ["synth", "bulk-high-rolling", "--dataset", "v7-minituber", "--out", str(tmp_path)],
    )
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "has no repose test to plant heaps in" in result.output
    assert not (tmp_path / "dataset").exists()
