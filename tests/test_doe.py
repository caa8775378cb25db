"""The study's DoE route on synthetic responses: a 12-run Plackett-Burman screen of the six
contact factors, steepest ascent, a 17-run Box-Behnken on X2, X5, X6 with its Design-Expert
ANOVA, and the solve for X5, X6 at 26.7° with X2 held at 0.445."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from potatodem.errors import PotatodemError
from potatodem.fitting.doe import (
    QuadraticRSM,
    box_behnken,
    bracket,
    optimise_to_target,
    plackett_burman,
    screen,
    steepest_ascent,
)

# Level ranges in the spirit of the potato DEM literature (assumed; the study's Table 3 is lost).
SIX_CONTACT_FACTORS = {
    "X1": (0.4, 0.7),  # tuber-steel restitution
    "X2": (0.3, 0.6),  # tuber-steel static friction
    "X3": (0.01, 0.05),  # tuber-steel rolling friction
    "X4": (0.3, 0.6),  # tuber-tuber restitution
    "X5": (0.3, 0.6),  # tuber-tuber static friction
    "X6": (0.01, 0.05),  # tuber-tuber rolling friction
}
SURFACE_FACTORS = {"X2": (0.35, 0.445, 0.54), "X5": (0.35, 0.45, 0.55), "X6": (0.01, 0.025, 0.04)}
CODED = [f"{n}_coded" for n in SURFACE_FACTORS]
TRUE_COEF = [26.0, 0.4, 1.5, 1.1, 0.05, -0.2, 0.3, -0.15, -0.6, 0.25]  # b0, A, B, C, AB.., A²..


def quadratic_aor(coded: np.ndarray) -> np.ndarray:
    a, b, c = coded.T
    features = np.column_stack([np.ones(len(a)), a, b, c, a * b, a * c, b * c, a**2, b**2, c**2])
    return features @ np.array(TRUE_COEF)


def test_the_12_run_plackett_burman_is_orthogonal_and_balanced():
    design = plackett_burman(SIX_CONTACT_FACTORS)
    coded = design[[c for c in design.columns if c.endswith("_coded")]].to_numpy()
    assert coded.shape == (12, 11)
    assert design.attrs["dummies"] == [f"dummy{k}" for k in range(1, 6)]
    np.testing.assert_array_equal(coded.sum(axis=0), 0)
    np.testing.assert_array_equal(coded.T @ coded, 12 * np.eye(11))
    np.testing.assert_array_equal(coded[0], [1, 1, -1, 1, 1, 1, -1, -1, -1, 1, -1])
    np.testing.assert_array_equal(coded[-1], -1)
    assert set(design["X6"]) == {0.01, 0.05}


def test_the_plackett_burman_is_pydoe3s_table_in_plackett_and_burmans_form():
    import pyDOE3

    design = plackett_burman(SIX_CONTACT_FACTORS)
    coded = design[[c for c in design.columns if c.endswith("_coded")]].to_numpy()
    library = pyDOE3.pbdesign(11)
    np.testing.assert_array_equal(coded, -library[:, ::-1])  # the same runs, columns reversed
    generator = coded[0]
    for shift in range(11):  # each run the previous one shifted right: the cyclic generator
        np.testing.assert_array_equal(coded[shift], np.roll(generator, shift))
    for name, (low, high) in SIX_CONTACT_FACTORS.items():
        np.testing.assert_array_equal(
            design[name], np.where(design[f"{name}_coded"] > 0, high, low)
        )
    assert (np.abs(coded.T @ library) == 12).sum() == 11  # each column is one of pyDOE3's


def test_screening_finds_exactly_the_two_real_effects():
    design = plackett_burman(SIX_CONTACT_FACTORS)
    noise = np.random.default_rng(3).normal(0.0, 0.05, len(design))

    def aor_deg(p):  # strong inter-tuber static and rolling friction, nothing else
        return 26.0 + 8.0 * (p["X5"] - 0.45) / 0.15 + 40.0 * (p["X6"] - 0.03)

    run_noise = iter(noise)  # the callable is called once per run, in run order
    result = screen(design, lambda p: aor_deg(p) + next(run_noise))
    assert result.significant == ["X5", "X6"]
    assert result.effects.loc["X5", "effect"] == pytest.approx(16.0, abs=0.1)
    assert result.effects.loc["X6", "effect"] == pytest.approx(1.6, abs=0.1)
    assert result.effects.loc[["X5", "X6"], "contribution_percent"].sum() > 99
    assert result.effects.loc["X5", "significant_01"]
    assert result.r2 > 0.99 and result.adj_r2 < result.r2 and 0 < result.cv_percent < 1
    assert result.model["p"] < 0.01


def test_screening_reads_a_table_column_and_rejects_a_missing_cell():
    design = plackett_burman(SIX_CONTACT_FACTORS)
    design["aor_deg"] = 25.0 + design["X2_coded"] + 0.01 * np.arange(12) ** 2
    assert "X2" in screen(design, "aor_deg").significant
    design["aor_deg"] = design["aor_deg"].astype(object)
    design.loc[4, "aor_deg"] = "n/a"
    with pytest.raises(PotatodemError, match="run 4: the response is missing"):
        screen(design, "aor_deg")


def test_steepest_ascent_moves_toward_the_target_and_brackets_it():
    effects = {"X2": 0.8, "X5": 3.0, "X6": 2.0}
    path = steepest_ascent(
        effects,
        ["X5", "X6"],
        base_point={"X5": 0.3, "X6": 0.01},
        step={"X5": 0.05, "X6": 0.005},
        target=26.7,
        base_response=22.0,
    )
    assert list(path.index) == list(range(7))
    assert np.all(np.diff(path["X5"]) > 0) and np.all(np.diff(path["X6"]) > 0)

    def aor_deg(p):
        return 15.0 + 20.0 * p["X5"] + 300.0 * p["X6"]

    found = bracket(path, aor_deg, 26.7)
    low, high = found["responses"]
    assert low <= 26.7 <= high and found["steps"][1] == found["steps"][0] + 1
    descending = steepest_ascent(effects, ["X5"], {"X5": 0.6}, {"X5": 0.05}, 26.7, 30.0)
    assert np.all(np.diff(descending["X5"]) < 0)
    with pytest.raises(PotatodemError, match="do not bracket"):
        bracket(path, [1.0] * len(path), 26.7)


def test_box_behnken_has_12_edge_midpoints_and_5_centres():
    design = box_behnken(SURFACE_FACTORS)
    coded = design[CODED].to_numpy()
    assert len(design) == 17
    edges, centres = coded[:12], coded[12:]
    np.testing.assert_array_equal(centres, 0)
    assert all(sorted(np.abs(row)) == [0, 1, 1] for row in edges)
    assert len({tuple(row) for row in edges}) == 12
    np.testing.assert_array_equal(coded.sum(axis=0), 0)
    assert set(design["X2"]) == {0.35, 0.445, 0.54}


def test_box_behnken_is_pydoe3s_and_orthogonal_and_balanced():
    import pyDOE3

    design = box_behnken(SURFACE_FACTORS)
    coded = design[CODED].to_numpy()
    np.testing.assert_array_equal(coded, pyDOE3.bbdesign(3, center=5))
    for column in coded.T:  # balanced: 4 runs low, 4 high, 9 at the centre level
        assert (column == -1).sum() == 4 and (column == 1).sum() == 4 and (column == 0).sum() == 9
    a, b, c = coded.T
    linear_and_interactions = np.column_stack([a, b, c, a * b, a * c, b * c])
    gram = linear_and_interactions.T @ linear_and_interactions
    np.testing.assert_array_equal(gram, np.diag([8, 8, 8, 4, 4, 4]))  # mutually orthogonal
    squares = coded**2  # each square is orthogonal to every linear and interaction column
    np.testing.assert_array_equal(linear_and_interactions.T @ (squares - squares.mean(0)), 0)
    assert len(box_behnken(SURFACE_FACTORS, centre_points=3)) == 15
    assert len(box_behnken(SURFACE_FACTORS, centre_points=0)) == 12
    with pytest.raises(PotatodemError, match="centre_points"):
        box_behnken(SURFACE_FACTORS, centre_points=-1)


def test_the_quadratic_surface_recovers_known_coefficients_with_r2_of_1():
    design = box_behnken(SURFACE_FACTORS)
    y = quadratic_aor(design[CODED].to_numpy())
    model = QuadraticRSM(factors=SURFACE_FACTORS).fit(design, y)
    assert model.terms_ == ["A", "B", "C", "AB", "AC", "BC", "A²", "B²", "C²"]
    np.testing.assert_allclose(model.coef_, TRUE_COEF, atol=1e-10)
    assert model.r2_ == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(model.predict(design), y, atol=1e-10)
    assert list(model.anova_.index) == (
        ["Model"] + model.terms_ + ["Residual", "Lack of Fit", "Pure Error", "Cor Total"]
    )


def test_the_actual_equation_predicts_what_the_coded_one_does():
    design = box_behnken(SURFACE_FACTORS)
    model = QuadraticRSM(factors=SURFACE_FACTORS).fit(design, quadratic_aor(design[CODED].values))
    actual = model.actual_coefficients()
    assert list(actual)[:5] == ["intercept", "X2", "X5", "X6", "X2·X5"] and "X6²" in actual
    x2, x5, x6 = 0.4, 0.5, 0.03
    values = {"X2": x2, "X5": x5, "X6": x6}
    by_hand = actual["intercept"] + sum(
        c * np.prod([values[f] for f in name.replace("²", "·" + name[:2]).split("·")])
        for name, c in actual.items()
        if name != "intercept"
    )
    assert by_hand == pytest.approx(model.predict(pd.DataFrame([values]))[0], rel=1e-9)
    assert model.equation("AoR").startswith("AoR = 26 +0.4·A")


def noisy_surface(drop=()):
    design = box_behnken(SURFACE_FACTORS)
    noise = np.random.default_rng(7).normal(0.0, 0.05, len(design))
    y = quadratic_aor(design[CODED].to_numpy()) + noise
    return QuadraticRSM(factors=SURFACE_FACTORS, drop=drop).fit(design, y)


def test_the_anova_adds_up_and_lack_of_fit_passes_for_the_right_model():
    model = noisy_surface()
    table = model.anova_
    assert table.loc["Model", "df"] == 9 and table.loc["Residual", "df"] == 7
    assert table.loc["Pure Error", "df"] == 4 and table.loc["Lack of Fit", "df"] == 3
    assert table.loc["Cor Total", "df"] == 16
    ss = table["sum_of_squares"]
    assert ss["Model"] + ss["Residual"] == pytest.approx(ss["Cor Total"])
    assert ss["Lack of Fit"] + ss["Pure Error"] == pytest.approx(ss["Residual"])
    # Linear and interaction columns of a BBD are orthogonal: SS = n_at_±1 · b² · 2... = 8 b²
    assert ss["B"] == pytest.approx(8 * model.coef_[2] ** 2)
    assert table.loc["Model", "p"] < 1e-4 and table.loc["Lack of Fit", "p"] > 0.05
    assert table.loc["AB", "p"] > 0.05 and table.loc["B²", "p"] < 0.01
    assert 0.99 < model.r2_ <= 1 and model.pred_r2_ < model.adj_r2_ < model.r2_
    assert model.cv_percent_ == pytest.approx(100 * model.std_dev_ / model.mean_)
    assert model.adeq_precision_ > 4


def test_lack_of_fit_flags_a_model_missing_a_strong_quadratic_term():
    model = noisy_surface(drop=["B²"])
    assert "B²" not in model.anova_.index
    assert model.anova_.loc["Lack of Fit", "p"] < 0.01


def test_the_solve_at_26_7_deg_with_x2_held_at_0_445_hits_the_target():
    model = noisy_surface()
    solution = optimise_to_target(model, 26.7, fixed={"X2": 0.445})
    values = solution["values"]
    assert values["X2"] == 0.445 and solution["free"] == ["X5", "X6"]
    assert solution["predicted"] == pytest.approx(26.7, abs=1e-6)
    point = pd.DataFrame([values])
    assert model.predict(point)[0] == pytest.approx(26.7, abs=1e-6)
    assert 0.35 <= values["X5"] <= 0.55 and 0.01 <= values["X6"] <= 0.04
    assert "nearest the design centre" in solution["note"]
    curve = solution["solution_curve"]
    assert len(curve) > 3 and list(curve.columns) == ["X5", "X6"]
    on_curve = curve.assign(X2=0.445)[list(SURFACE_FACTORS)]
    np.testing.assert_allclose(model.predict(on_curve), 26.7, atol=1e-8)
    one_free = optimise_to_target(model, 26.7, fixed={"X2": 0.445, "X6": 0.024})
    assert one_free["predicted"] == pytest.approx(26.7, abs=1e-6)
    with pytest.raises(PotatodemError, match="does not reach 60"):
        optimise_to_target(model, 60.0, fixed={"X2": 0.445})


def test_the_pareto_chart_is_written(tmp_path):
    from potatodem.plots import pareto_plot

    design = plackett_burman(SIX_CONTACT_FACTORS)
    rng = np.random.default_rng(1)
    result = screen(design, 26.0 + 2 * design["X5_coded"] + rng.normal(0, 0.1, 12))
    pareto_plot(result, tmp_path / "pareto.png")
    assert (tmp_path / "pareto.png").stat().st_size > 1000


# 17 Box-Behnken runs (the design above, run order) and the ANOVA of the full quadratic as
# statsmodels 0.15 prints it: ols("y ~ A+B+C+A:B+A:C+B:C+I(A**2)+I(B**2)+I(C**2)") and
# anova_lm(typ=3) — an independent implementation of the partial sums of squares.
REFERENCE_AOR_DEG = [23.4, 26.315, 24.086, 27.155, 24.377, 26.95, 25.603, 27.467, 23.325, 24.919,
                     25.774, 28.568, 26.005, 25.953, 25.999, 26.035, 25.933]  # fmt: skip
STATSMODELS_TYPE3 = {  # term: (sum of squares, p)
    "A": (1.3357951249999807, 3.8722838101816044e-08),
    "B": (18.24684050000004, 4.2417056562544496e-12),
    "C": (9.735078124999976, 3.815600721214869e-11),
    "AB": (0.005928999999999566, 0.13605105851499402),
    "AC": (0.12567024999999996, 0.00011129147994203695),
    "BC": (0.3599999999999955, 3.4822553675344935e-06),
    "A²": (0.09052164473684694, 0.0003099951369196744),
    "B²": (1.512633223684226, 2.5159511076591543e-08),
    "C²": (0.28655059210524864, 7.5031019081494276e-06),
    "Residual": (0.014634749999999992, None),
}


def test_the_anova_agrees_with_statsmodels_type3_to_1e_6():
    design = box_behnken(SURFACE_FACTORS)
    model = QuadraticRSM(factors=SURFACE_FACTORS).fit(design, REFERENCE_AOR_DEG)
    for term, (ss, p) in STATSMODELS_TYPE3.items():
        assert model.anova_.loc[term, "sum_of_squares"] == pytest.approx(ss, rel=1e-6)
        if p is not None:
            assert model.anova_.loc[term, "p"] == pytest.approx(p, rel=1e-6)
    assert model.r2_ == pytest.approx(0.9995379649280056, rel=1e-9)
    assert model.adj_r2_ == pytest.approx(0.9989439198354414, rel=1e-9)
    assert model.coef_[0] == pytest.approx(25.985, rel=1e-9)


def test_a_constant_response_has_nothing_to_screen_or_fit():
    design = plackett_burman(SIX_CONTACT_FACTORS)
    with pytest.raises(PotatodemError, match="nothing to screen"):
        screen(design, [26.0] * 12)
    with pytest.raises(PotatodemError, match="nothing to fit"):
        QuadraticRSM(factors=SURFACE_FACTORS).fit(box_behnken(SURFACE_FACTORS), [26.0] * 17)
