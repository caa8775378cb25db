"""Real LIGGGHTS runs of the guide deck: two spheres in a semicircular guide behave like
two equal pendulum bobs, and the tuber–tuber calibration runs end to end."""

from __future__ import annotations

import json
import math

import pytest
from helpers import study_card
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.experiments import guide
from potatodem.presets import get_preset
from potatodem.workflows.guide import calibrate_tuber_tuber, summary

pytestmark = pytest.mark.liggghts


def test_equal_spheres_with_e_0786_from_100_mm_rise_to_the_equal_mass_heights(tmp_path):
    # H2 = H0 ((1 + e)/2)^2 = 79.7 mm and H1 = H0 ((1 - e)/2)^2 = 1.14 mm
    card = study_card(restitution=0.786, friction=0.0).with_pair(
        "restitution", "potato", "steel", 0.051
    )
    shape = guide.GuideGeometry.of(card, 0.5, 0.03, 0.014)
    spec = guide.guide_spec(card, shape, 0.1, get_preset("quick"), label="equal spheres")
    out = RunStore(tmp_path).run(spec).result["observables"]
    striker, target = guide.equal_mass_rises(100.0, 0.786)
    assert out["target_rise_mm"] == pytest.approx(target, rel=0.02)
    assert out["striker_rise_mm"] == pytest.approx(striker, abs=0.2)
    assert out["release_height_mm"] == pytest.approx(100.0, abs=0.01)
    # the frictionless guide hardly slows the striker on its way down ...
    assert out["impact_speed_m_s"] == pytest.approx(math.sqrt(2 * 9.81 * 0.1), rel=0.005)
    # ... and nothing spins: no energy is stored in rotation (0.002 rad/s is 1e-10 of it)
    assert out["max_spin_rad_s"] < 0.01
    # the target waits at rest where it was put, and the first swing ends cleanly
    assert out["target_drift_before_impact_mm"] < 0.01
    assert not out["striker_apex_cut"]


def test_the_smoke_calibration_writes_result_plot_include_and_three_estimates(tmp_path):
    result = calibrate_tuber_tuber(
        load_dataset("dutch15"),
        get_preset("smoke"),
        RunStore(tmp_path / "runs"),
        tmp_path / "out",
        workers=2,
    )
    saved = json.loads((tmp_path / "out" / "result.json").read_text())
    assert saved["calibrated"]["value"] == result["calibrated"]["value"]
    for key in (
        "measured",
        "sweep",
        "fits",
        "calibrated",
        "consistency",
        "confirmation",
        "validation",
        "study",
        "runs",
        "engine",
        "tool",
        "files",
        "assumptions",
    ):
        assert key in saved
    cal = saved["calibrated"]
    h1, joint, h2 = cal["h1_only"]["value"], cal["joint"]["value"], cal["h2_only"]["value"]
    # the study's rises break momentum conservation for equal spheres: H1 wants a lower e,
    # H2 a higher one, and the joint value lies between them
    assert h1 < joint < h2
    assert not saved["consistency"]["overlap"]
    assert "do not overlap" in saved["consistency"]["verdict"]
    assert saved["fits"]["striker_rise"]["r2"] > 0.99 and saved["fits"]["target_rise"]["r2"] > 0.99
    assert [r["release_height_mm"] for r in saved["validation"]] == [60, 80, 100]
    assert saved["confirmation"]["run"] == saved["validation"][-1]["run"]
    assert saved["study"]["value"] == 0.786
    assert "tests.pendulum.guide_restitution" in saved["assumptions"]
    png = (tmp_path / "out" / "restitution-tuber-tuber.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    include = (tmp_path / "out" / "material-card.liggghts").read_text()
    assert f"potato-potato coefficientRestitution = {joint:.4f}" in include
    restitution = next(
        ln for ln in include.splitlines() if "coefficientRestitution peratomtypepair" in ln
    )
    assert restitution.split("peratomtypepair")[1].split()[1] == repr(joint)  # potato-potato
    assert "do not overlap" in summary(saved)
