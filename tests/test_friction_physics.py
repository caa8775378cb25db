"""Real LIGGGHTS runs of the inclined-plane deck: the physics the friction calibration leans on.

A rotation-locked block slides when tan(angle) passes its friction coefficient; a sphere
rolls when tan(angle) passes its rolling-friction coefficient (the study's mu_r =
tan(alpha1) is exact for a sphere); and the smoke-preset sliding calibration reproduces
the measured 23.99°.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import study_card
from potatodem.campaign import RunStore
from potatodem.datasets import load_dataset
from potatodem.experiments import incline
from potatodem.presets import get_preset
from potatodem.shapes import Clump, CutSolid
from potatodem.workflows.friction import calibrate_friction, summary

pytestmark = pytest.mark.liggghts

# the bundled dataset's protocol: 1 deg/s after a 1 s ramp, onset at 2 mm
PROTOCOL = incline.InclineProtocol(
    tilt_rate_deg_s=1.0,
    ramp_s=1.0,
    max_angle_deg=40.0,
    onset_distance_m=0.002,
    settle_speed_m_s=1e-4,
    settle_window_s=0.02,
    settle_max_s=2.0,
)


def small_block() -> Clump:
    """Four 6 mm spheres in a 10 mm square: a small flat-bottomed clump."""
    centres = np.array([[x, y, 0.0] for x in (-0.005, 0.005) for y in (-0.005, 0.005)])
    return Clump(
        centres_m=centres,
        radii_m=np.full(4, 0.006),
        faces=("skin",) * 4,
        solid=CutSolid((0.011, 0.011, 0.006)),
    )


def ball(radius_m: float) -> Clump:
    """A sphere as a clump: LIGGGHTS wants two spheres per multisphere template, so two
    of the same radius 0.1 mm apart on the axis it rolls about (across the slope, y)."""
    return Clump(
        centres_m=np.array([[0.0, -5e-5, 0.0], [0.0, 5e-5, 0.0]]),
        radii_m=np.full(2, radius_m),
        faces=("skin", "skin"),
        solid=CutSolid((radius_m, radius_m + 5e-5, radius_m)),
    )


def test_a_rotation_locked_block_with_mu_0445_slides_within_1_degree_of_24_degrees(tmp_path):
    card = study_card(restitution=0.707).with_pair("friction", "potato", "steel", 0.445)
    spec = incline.incline_spec(
        card.with_pair("rolling_friction", "potato", "steel", 0.0),
        small_block(),
        PROTOCOL,
        get_preset("smoke"),
        label="block",
        rotation_locked=True,
    )
    out = RunStore(tmp_path).run(spec).result["observables"]
    critical = math.degrees(math.atan(0.445))
    assert critical == pytest.approx(23.99, abs=0.01)
    assert out["onset"]
    assert abs(out["onset_angle_deg"] - critical) < 1.0
    # Coulomb: it cannot slide before the critical angle, and it did not turn
    assert out["onset_angle_deg"] > critical
    assert out["rotation_at_onset_deg"] == pytest.approx(0.0, abs=1e-6)
    assert out["settle_kinetic_energy_j"] < out["settle_criterion_j"]


def test_a_sphere_with_mu_r_02_rolls_within_1_degree_of_atan_02(tmp_path):
    card = (
        study_card(restitution=0.707)
        .with_pair("friction", "potato", "steel", 1.0)
        .with_pair("rolling_friction", "potato", "steel", 0.2)
    )
    spec = incline.incline_spec(card, ball(0.014), PROTOCOL, get_preset("smoke"), label="sphere")
    out = RunStore(tmp_path).run(spec).result["observables"]
    critical = math.degrees(math.atan(0.2))
    assert out["onset"]
    assert critical < out["onset_angle_deg"] < critical + 1.0
    # it rolled: 2 mm on a 14 mm sphere is a turn of about 8 degrees
    assert out["rotation_at_onset_deg"] > 5.0


def test_the_smoke_sliding_calibration_reproduces_the_measured_23_99_degrees(tmp_path):
    dataset = load_dataset("dutch15")
    result = calibrate_friction(
        dataset,
        "sliding",
        get_preset("smoke"),
        RunStore(tmp_path / "runs"),
        tmp_path / "out",
        workers=2,
    )
    assert result["measured"]["angle_deg"] == pytest.approx(23.99, abs=0.01)
    confirmation = result["confirmation"]
    assert confirmation["reproduced"]
    assert abs(confirmation["error_deg"]) <= confirmation["tolerance_deg"]
    # rotation locked: the DEM coefficient sits below tan(alpha0) by the onset rule's lag only
    value = result["calibrated"]["value"]
    lag = result["plain_tan"]["expected_lag_deg"]
    assert value < 0.445
    assert value == pytest.approx(math.tan(math.radians(23.989 - lag)), abs=0.002)
    assert result["protocol"]["restitution"] == pytest.approx(0.707)
    files = result["files"]
    saved = json.loads((tmp_path / "out" / "result.json").read_text())
    assert saved["calibrated"]["value"] == pytest.approx(value)
    png = (tmp_path / "out" / "friction-sliding-tuber-steel.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    include = (tmp_path / "out" / "material-card.liggghts").read_text()
    assert "coefficientFriction" in include and f"{value:.4f}" in include
    assert files["plot"].endswith(".png")
    assert "mu_s" in summary(result)
