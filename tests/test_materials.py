"""The material card: the study's elastic constants, the Rayleigh time step, and the
contact matrices LIGGGHTS reads row-major over (potato, steel)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from potatodem.errors import PotatodemError
from potatodem.materials import (
    ATOM_TYPES,
    PAIR_PROPERTIES,
    card_from_dataset,
    check_range,
    rayleigh_time_step,
    youngs_modulus_from_shear,
)


def test_g_1_34_mpa_and_nu_0_35_give_e_3_618_mpa():
    assert youngs_modulus_from_shear(1.34e6, 0.35) == pytest.approx(3.618e6, rel=1e-12)


def test_a_5_mm_potato_sphere_has_a_rayleigh_step_of_0_503_ms():
    assert rayleigh_time_step(0.005, 1200, 1.34e6, 0.35) == pytest.approx(5.03e-4, rel=0.005)


def test_the_rayleigh_step_halves_with_the_radius_and_shrinks_for_a_stiffer_tuber():
    base = rayleigh_time_step(0.005, 1200, 1.34e6, 0.35)
    assert rayleigh_time_step(0.0025, 1200, 1.34e6, 0.35) == pytest.approx(base / 2)
    assert rayleigh_time_step(0.005, 1200, 4 * 1.34e6, 0.35) == pytest.approx(base / 2)


def test_the_study_runs_at_20_percent_of_the_rayleigh_step(card):
    assert card.time_step(0.005, 0.20) == pytest.approx(
        0.20 * rayleigh_time_step(0.005, 1200, 1.34e6, 0.35), rel=1e-12
    )
    assert card.time_step(0.005, 0.30) == pytest.approx(
        0.30 * rayleigh_time_step(0.005, 1200, 1.34e6, 0.35), rel=1e-12
    )  # the limit itself


def test_35_percent_of_the_rayleigh_step_is_refused_above_the_30_percent_limit(card):
    with pytest.raises(PotatodemError, match=r"35 ?%.*30 ?%"):
        card.time_step(0.005, 0.35)


@pytest.mark.parametrize("fraction", [0.0, -0.2, 1.5, math.nan])
def test_a_fraction_outside_0_to_1_is_refused(card, fraction):
    with pytest.raises(PotatodemError, match="time-step fraction"):
        card.time_step(0.005, fraction)


def test_a_fast_impact_can_only_shorten_the_step(card):
    rayleigh_only = card.time_step(0.005, 0.20)
    impact = card.time_step(0.005, 0.20, impact_speed_m_s=math.sqrt(2 * 9.81 * 0.35))
    assert 0 < impact <= rayleigh_only


def test_a_28_mm_sphere_hitting_steel_at_2_6_m_s_stays_in_contact_about_2_2_ms(card):
    assert card.contact_time(0.014, 2.6) == pytest.approx(2.2e-3, rel=0.05)


# --------------------------------------------------------------------------- matrices


def test_matrices_are_symmetric_and_row_major_over_potato_steel_flesh(card):
    assert ATOM_TYPES == ("potato", "steel", "flesh")
    # flesh (cut-face spheres) follows potato until a dataset sets it
    assert card.matrix("restitution") == [0.79, 0.707, 0.79, 0.707, 0.5, 0.707, 0.79, 0.707, 0.79]
    assert card.matrix("friction")[:3] == [0.453, 0.445, 0.453]
    for prop in PAIR_PROPERTIES:
        m = np.array(card.matrix(prop)).reshape(3, 3)
        assert (m == m.T).all()
        assert card.pair(prop, "steel", "potato") == card.pair(prop, "potato", "steel")


def test_a_flesh_value_once_set_no_longer_follows_potato(card):
    wet = card.with_pair("friction", "flesh", "steel", 0.6)
    assert wet.pair("friction", "flesh", "steel") == 0.6
    assert wet.pair("friction", "potato", "steel") == 0.445
    assert wet.matrix("friction")[5] == 0.6 and wet.matrix("friction")[7] == 0.6


def test_the_deck_context_lists_type_1_potato_2_steel_3_flesh(card):
    context = card.deck_context()
    assert context["n_types"] == 3
    assert context["youngs_modulus"] == [3.618e6, 2.0e11, 3.618e6]
    assert context["poisson_ratio"] == [0.35, 0.30, 0.35]
    assert context["restitution"] == card.matrix("restitution")


def test_with_pair_changes_one_coefficient_in_a_copy(card):
    tuned = card.with_pair("restitution", "steel", "potato", 0.726)
    assert tuned.matrix("restitution")[:5] == [0.79, 0.726, 0.79, 0.726, 0.5]
    assert tuned.pair("restitution", "flesh", "steel") == 0.726  # flesh follows potato
    assert tuned.matrix("friction") == card.matrix("friction")
    assert card.matrix("restitution")[:5] == [0.79, 0.707, 0.79, 0.707, 0.5]  # untouched


@pytest.mark.parametrize(
    ("prop", "value"),
    [
        ("restitution", 1.2),
        ("restitution", 0.0),
        ("restitution", 0.05),
        ("restitution", -0.7),
        ("restitution", math.nan),
        ("friction", -0.1),
        ("friction", 11.0),
        ("rolling_friction", math.inf),
        ("friction", "high"),
    ],
)
def test_with_pair_refuses_a_coefficient_out_of_range(card, prop, value):
    with pytest.raises(PotatodemError, match=f"potato-steel {prop}"):
        card.with_pair(prop, "potato", "steel", value)


@pytest.mark.parametrize(
    ("prop", "value"),
    [("restitution", 1.0), ("restitution", 0.051), ("friction", 0.0), ("rolling_friction", 10.0)],
)
def test_with_pair_accepts_the_ends_of_the_range(card, prop, value):
    assert card.with_pair(prop, "potato", "steel", value).pair(prop, "potato", "steel") == value


def test_check_range_says_which_value_and_which_range():
    assert check_range("release height (m)", "0.35", 0.0, 5.0) == 0.35
    with pytest.raises(PotatodemError, match=r"release height \(m\) = 6 is outside \(0, 5\]"):
        check_range("release height (m)", 6.0, 0.0, 5.0, open_low=True)
    with pytest.raises(PotatodemError, match="must be a number, got None"):
        check_range("release height (m)", None, 0.0, 5.0)


def test_the_dutch15_card_is_the_studys_edem_table():
    from potatodem.datasets import load_dataset

    card = card_from_dataset(load_dataset("dutch15"))
    assert card.density_kg_m3 == 1200
    assert card.youngs_modulus_pa["potato"] == pytest.approx(3.618e6)
    assert card.youngs_modulus_pa["steel"] == 2.0e11
    assert card.matrix("restitution")[:2] == [0.79, 0.707]
    assert card.pair("friction", "potato", "steel") == 0.445
    assert card.pair("rolling_friction", "potato", "steel") == 0.269
    assert card.pair("rolling_friction", "potato", "potato") == 0.024
