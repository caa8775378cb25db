"""The pile deck as written (no LIGGGHTS): composition, insertion, time step, walls."""

from __future__ import annotations

import json
import math
import re

import helpers
import numpy as np
import pytest
from helpers import study_card
from potatodem import geometry
from potatodem.errors import PotatodemError
from potatodem.experiments import pile
from potatodem.presets import get_preset
from potatodem.shapes.mix import ClumpMix

SMOKE = get_preset("smoke")


@pytest.fixture(scope="module")
def two_template_mix() -> ClumpMix:
    return helpers.two_template_mix()


def insert_fixes(deck: str) -> list[str]:
    return [line for line in deck.splitlines() if re.match(r"fix\s+ins\d+ ", line)]


def test_exact_counts_split_the_total_by_largest_remainder():
    shares = [0.08, 0.05, 0.06, 0.08, 0.10, 0.07, 0.31, 0.25]
    counts = pile._exact_counts(shares, 100)
    assert counts == [8, 5, 6, 8, 10, 7, 31, 25]
    counts = pile._exact_counts(shares, 7)
    assert sum(counts) == 7
    assert all(abs(c - 7 * s) < 1 for c, s in zip(counts, shares, strict=True))
    assert pile._exact_counts([1, 1, 1], 3) == [1, 1, 1]


def test_a_sampled_pile_inserts_all_clumps_from_the_mix_in_one_fix(two_template_mix):
    spec = pile.pile_spec(study_card(), two_template_mix, 30, SMOKE, "sampled")
    fixes = insert_fixes(spec.deck)
    assert len(fixes) == 1
    assert "distributiontemplate tuber_mix nparticles 30 " in fixes[0]
    assert "orientation random" in fixes[0] and "all_in yes" in fixes[0]
    assert "fix  bodies all multisphere allow_group_and_set yes" in spec.deck
    # the flesh typing comes after the insertion step and before the settling
    assert spec.deck.index("run  1") < spec.deck.index("set group flesh type 3")
    assert spec.deck.index("set group flesh type 3") < spec.deck.index("label settle")
    assert set(two_template_mix.template_files()) <= set(spec.inputs)


def test_an_exact_pile_gives_each_template_its_own_insertion(two_template_mix):
    spec = pile.pile_spec(
        study_card(), two_template_mix, 10, SMOKE, "exact", exact_composition=True
    )
    fixes = insert_fixes(spec.deck)
    assert [re.search(r"nparticles (\d+)", f).group(1) for f in fixes] == ["7", "3"]
    assert "distributiontemplate only_tpl1 " in fixes[0]
    assert "distributiontemplate only_tpl2 " in fixes[1]
    # the rate makes the whole count due in the first step
    dt = spec.parameters["time_step_s"]
    rate = float(re.search(r"particlerate (\S+)", fixes[0]).group(1))
    assert rate * dt == pytest.approx(7.0)
    manifest = json.loads(spec.inputs[pile.MANIFEST])
    assert [t["clump_type"] for t in manifest["templates"]] == [1, 2]


def test_the_time_step_resolves_the_landing_impact(two_template_mix):
    card = study_card()
    spec = pile.pile_spec(card, two_template_mix, 30, SMOKE, "dt")
    fall_speed = math.sqrt(2 * 9.81 * spec.parameters["fill_top_m"])
    expected = card.time_step(
        two_template_mix.min_radius_m(), SMOKE.time_step_fraction, impact_speed_m_s=fall_speed
    )
    assert spec.parameters["time_step_s"] == pytest.approx(expected)
    assert f"timestep        {expected!r}" in spec.deck


def test_the_insertion_region_fits_the_clumps_between_the_walls(two_template_mix):
    spec = pile.pile_spec(study_card(), two_template_mix, 200, SMOKE, "tall")
    region = [
        float(v) for v in re.search(r"region fill block (.*) units box", spec.deck).group(1).split()
    ]
    half = pile.PLATE_SIZE_M / 2
    assert -half < region[0] and region[1] < half and region[4] > 0.0
    volume = (region[1] - region[0]) * (region[3] - region[2]) * (region[5] - region[4])
    clumps = 200 * sum(e.number_fraction * e.volume_m3 for e in two_template_mix.entries)
    assert clumps / volume == pytest.approx(pile.INSERT_VOLUME_FRACTION, rel=0.05)
    walls = geometry.read_stl(spec.inputs["walls.stl"])
    assert walls.points[:, 2].max() > region[5]


def test_a_pile_refuses_no_clumps_and_a_plate_narrower_than_a_clump(two_template_mix):
    with pytest.raises(PotatodemError, match="at least 1"):
        pile.pile_spec(study_card(), two_template_mix, 0, SMOKE, "none")
    with pytest.raises(PotatodemError, match="narrower than the largest clump"):
        pile.pile_spec(study_card(), two_template_mix, 5, SMOKE, "narrow", plate_size_m=0.05)


def test_box_walls_are_four_inward_facing_rectangles_around_the_plate():
    walls = geometry.box_walls(0.3, 0.2, 0.1)
    triangles = walls.cells[0].data
    assert triangles.shape == (8, 3)
    p = walls.points[triangles]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    centre = p.mean(axis=1)
    assert (np.einsum("ij,ij->i", normal[:, :2], -centre[:, :2]) > 0).all()
    assert np.abs(normal[:, 2]).max() < 1e-12
    assert np.abs(walls.points[:, 0]).max() == pytest.approx(0.15)
    assert walls.points[:, 2].max() == pytest.approx(0.1)
