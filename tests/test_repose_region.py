"""The answer of the repose calibration as a region: likelihood band, equivalence curve,
the combination one angle determines, on surfaces whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from potatodem.fitting import doe, region
from potatodem.workflows import repose as workflow

BOX = {"X5": (0.4, 0.6), "X6": (0.03, 0.08)}
A, B, C = 10.0, 20.0, 150.0  # angle = A + B·X5 + C·X6
SE = 0.8  # the plane's prediction standard error, the same everywhere
TARGET, SD, N = 26.7, 2.0, 10


def plane(points: np.ndarray):
    return A + B * points[:, 0] + C * points[:, 1], np.full(len(points), SE)


def test_on_a_plane_the_region_is_the_band_between_two_parallel_lines():
    variance = SD**2 / N
    point = {"X5": 0.5, "X6": (TARGET - A - B * 0.5) / C}  # on the curve
    out = region.likelihood_region(plane, BOX, TARGET, variance, point)
    half = region.Z95 * math.sqrt(SE**2 + variance)
    # every grid point is inside exactly when the plane is within ±half of the target
    grid = region.grid_points(BOX)
    expected = np.abs(A + B * grid[:, 0] + C * grid[:, 1] - TARGET) <= half
    inside = np.array([c == "1" for row in out["grid"]["inside_rows"] for c in row])
    assert inside.tolist() == expected.tolist()
    assert 0.2 < out["fraction_of_box"] < 0.9  # a band, neither empty nor the whole box
    # the determined combination is the plane's normalised gradient
    norm = math.hypot(B, C)
    det = out["determined"]
    assert det["combination"]["X5"] == pytest.approx(B / norm, abs=1e-6)
    assert det["combination"]["X6"] == pytest.approx(C / norm, abs=1e-6)
    assert det["value"] == pytest.approx((TARGET - A) / norm, rel=1e-6)
    assert det["half_width"] == pytest.approx(half / norm, rel=1e-6)
    assert det["open_direction"]["X5"] == pytest.approx(-C / norm, abs=1e-6)
    # the curve lies on the plane's target level, the edges at ±half, all parallel
    (curve,) = out["curve"]
    for p in curve:
        assert A + B * p["X5"] + C * p["X6"] == pytest.approx(TARGET, abs=1e-6)
        assert p["half_width_deg"] == pytest.approx(half)
    for label, sign in (("low", -1), ("high", 1)):
        (edge,) = out["band_edges"][label]
        for p in edge:
            assert A + B * p["X5"] + C * p["X6"] == pytest.approx(TARGET + sign * half, abs=1e-6)
    # the curve's ends: X6 = (TARGET − A − B·X5) / C at the box's X5 limits
    ends = out["curve_extent"]
    assert ends["X5"] == pytest.approx([0.4, 0.6])
    assert ends["X6"][1] == pytest.approx((TARGET - A - B * 0.4) / C, abs=1e-9)
    assert ends["X6"][0] == pytest.approx((TARGET - A - B * 0.6) / C, abs=1e-9)
    words = " ".join(out["words"])
    assert f"{B / norm:.2f}·X5 + {C / norm:.2f}·X6" in words
    assert "along the equivalence curve X5 runs from 0.4 to 0.6" in words


def test_a_wider_measurement_widens_the_band_and_the_combination_s_half_width():
    point = {"X5": 0.5, "X6": 0.05}
    narrow = region.likelihood_region(plane, BOX, TARGET, 0.0, point)
    wide = region.likelihood_region(plane, BOX, TARGET, 9.0, point)
    assert wide["fraction_of_box"] > narrow["fraction_of_box"]
    ratio = wide["determined"]["half_width"] / narrow["determined"]["half_width"]
    assert ratio == pytest.approx(math.sqrt(SE**2 + 9.0) / SE)


def test_a_surface_that_misses_the_target_has_no_curve_and_says_so():
    def low(points):
        return 20.0 + 0.0 * points[:, 0] + 10.0 * points[:, 1], np.full(len(points), 0.5)

    out = region.likelihood_region(low, BOX, TARGET, 0.1, {"X5": 0.5, "X6": 0.05})
    assert out["curve"] == [] and out["curve_extent"] is None and out["extent"] is None
    assert out["fraction_of_box"] == 0.0
    words = " ".join(out["words"])
    assert "does not reach 26.7 inside the box" in words and "the region is empty" in words


def test_the_surface_s_prediction_se_is_ols_s_standard_error_of_the_mean():
    levels = {"X2": (0.375, 0.45, 0.525), "X5": (0.4, 0.5, 0.6), "X6": (0.0325, 0.055, 0.0775)}
    design = doe.box_behnken(levels)
    rng = np.random.default_rng(3)
    x = design[list(levels)]
    y = 10 + 20 * x["X5"] + 150 * x["X6"] - 30 * (x["X5"] - 0.5) ** 2 + rng.normal(0, 1.5, len(x))
    model = doe.QuadraticRSM(factors=levels).fit(x, y)
    coded = design[[f"{n}_coded" for n in levels]].to_numpy(dtype=float)
    features = np.column_stack(
        [np.prod(coded[:, list(idx)], axis=1) for _, idx in doe.quadratic_terms(3)]
    )
    ols = sm.OLS(y.to_numpy(), sm.add_constant(features)).fit()
    probe = pd.DataFrame({"X2": [0.45, 0.4], "X5": [0.52, 0.45], "X6": [0.07, 0.04]})
    coded_probe = np.column_stack([doe.to_coded(probe[n], *levels[n]) for n in levels])
    probe_features = np.column_stack(
        [np.prod(coded_probe[:, list(idx)], axis=1) for _, idx in doe.quadratic_terms(3)]
    )
    expected = ols.get_prediction(sm.add_constant(probe_features, has_constant="add"))
    assert model.predict_se(probe) == pytest.approx(expected.se_mean, rel=1e-8)
    assert model.predict(probe) == pytest.approx(expected.predicted_mean, rel=1e-10)
    assert model.residual_df_ == 17 - 10


def test_the_pile_scatter_pools_the_replicate_piles_only():
    base = {"X1": 0.7, "X2": 0.445, "X3": 0.3, "X4": 0.8}
    log = [
        {"stage": "surface", **base, "X5": 0.5, "X6": 0.05, "angle_deg": a} for a in (24, 26, 28)
    ]
    log += [{"stage": "confirm", **base, "X5": 0.52, "X6": 0.07, "angle_deg": a} for a in (25, 27)]
    log += [{"stage": "surface", **base, "X5": 0.6, "X6": 0.05, "angle_deg": 40.0}]  # alone
    scatter = workflow.pile_scatter(log)
    # (8 + 2) / (2 + 1): the lone pile adds nothing
    assert scatter["df"] == 3 and scatter["sd_deg"] == pytest.approx(math.sqrt(10 / 3))
    assert sorted(g["n"] for g in scatter["groups"]) == [2, 3]
    assert region.pooled_sd([[1.0]]) == (pytest.approx(float("nan"), nan_ok=True), 0)


def test_the_report_shows_the_region_its_words_and_the_card_s_rule(tmp_path):
    import json
    from html import unescape

    from potatodem.report import write_report
    from report_fixture import calibration_dir

    folder = calibration_dir(tmp_path)
    path = folder / "repose-doe" / "result.json"
    result = json.loads(path.read_text())
    block = region.likelihood_region(plane, BOX, TARGET, SD**2 / N, {"X5": 0.5, "X6": 0.05})
    block["measured"] = {"angle_deg": TARGET, "sd_deg": SD, "sd_source": "the recording", "n": N}
    block["pile_scatter"] = {"sd_deg": 2.1, "df": 8, "groups": []}
    rule = workflow.RULE_CURVE.format(held="X2 held at 0.445")
    result["region"] = block
    result["calibrated"]["rule"] = rule
    path.write_text(json.dumps(result))
    html = unescape(write_report(folder).read_text(encoding="utf-8"))
    start = html.index("Likelihood region of (X5, X6)")
    part = html[start : start + 6000]
    assert "The rule that picked the card's pair" in html and rule in html
    assert "0.1322·X5 + 0.9912·X6" in part  # (B, C) / |(B, C)|
    assert "along the equivalence curve X5 runs from 0.4 to 0.6" in part
    assert "measured sd (°)</th><td>2 (the recording)" in part
