"""Real LIGGGHTS runs of the drop deck: the physics the calibration leans on."""

from __future__ import annotations

import pytest
from helpers import one_sphere, study_card
from potatodem.campaign import RunStore
from potatodem.experiments import drop
from potatodem.presets import get_preset
from potatodem.shapes import fill_with_spheres, single_cut_normal

pytestmark = pytest.mark.liggghts


def test_frictionless_sphere_with_e_07_rebounds_to_e_squared_of_350_mm(tmp_path):
    # Where the first overlapping step falls within the contact moves a single drop's
    # rebound by up to +-0.6 % (measured: 169.4-171.5 mm for releases 0.02 mm apart at
    # 40 steps per contact): the rebound is averaged over four release phases, a quarter
    # of the distance the sphere falls in one time step apart.
    store = RunStore(tmp_path)
    rebound = sphere_rebound_mm(store, study_card(restitution=0.7), get_preset("quick"))
    assert rebound == pytest.approx(0.7**2 * 350.0, rel=0.01)


def sphere_rebound_mm(store, card, preset, height_m=0.35):
    """A 14 mm sphere's rebound from ``height_m``, the mean over four releases a quarter of
    a time step of fall apart: where the impact falls within a time step moves a single
    run's rebound by up to 1 % (172.8 to 174.9 mm at e = 0.707 from 350 mm)."""
    sphere = one_sphere(0.014)
    speed = (2 * 9.81 * height_m) ** 0.5
    step = drop.drop_spec(card, sphere, height_m, preset, label="sphere").parameters["time_step_s"]
    rebounds = []
    for h in [height_m + k * speed * step / 4 for k in range(4)]:
        out = store.run(drop.drop_spec(card, sphere, h, preset, label="sphere")).result[
            "observables"
        ]
        assert out["release_gap_mm"] == pytest.approx(h * 1000, abs=0.2)
        assert out["impact_speed_m_s"] == pytest.approx((2 * 9.81 * h) ** 0.5, rel=0.01)
        rebounds.append(drop.rebound_at_nominal(out, h) * height_m / h)
    return sum(rebounds) / 4


def test_a_clump_rebounds_lower_than_a_sphere_with_the_same_pair_coefficient(tmp_path):
    preset = get_preset("smoke")
    clump = fill_with_spheres(
        single_cut_normal(0.05, 0.04, 0.028),
        preset.clump_spheres,
        grid_points=preset.clump_grid_points,
    )
    store = RunStore(tmp_path)
    clump_out = store.run(drop.drop_spec(study_card(0.707), clump, 0.35, preset, "clump"))
    clump_rebound = drop.rebound_at_nominal(clump_out.result["observables"], 0.35)
    sphere_rebound = sphere_rebound_mm(store, study_card(0.707), preset)
    assert sphere_rebound == pytest.approx(0.707**2 * 350.0, rel=0.01)
    assert clump_rebound < 0.9 * sphere_rebound


def test_rebound_rises_with_the_pair_restitution(tmp_path):
    preset = get_preset("smoke")
    clump = fill_with_spheres(
        single_cut_normal(0.05, 0.04, 0.028),
        preset.clump_spheres,
        grid_points=preset.clump_grid_points,
    )
    store = RunStore(tmp_path)
    rebounds = [
        drop.rebound_at_nominal(
            store.run(drop.drop_spec(study_card(e), clump, 0.35, preset, f"e{e}")).result[
                "observables"
            ],
            0.35,
        )
        for e in (0.7, 0.8, 0.9)
    ]
    assert rebounds[0] < rebounds[1] < rebounds[2]


def test_liggghts_takes_the_templates_mass_and_inertia_as_given(tmp_path):
    """The deck's ``mass`` and ``inertia_tensor`` reach LIGGGHTS: its log reports them, not
    an estimate of its own (its tries are then the fewest it accepts)."""
    import re

    import numpy as np

    preset = get_preset("smoke")
    clump = fill_with_spheres(single_cut_normal(0.05, 0.04, 0.028), preset.clump_spheres)
    card = study_card(0.707)
    outcome = RunStore(tmp_path).run(drop.drop_spec(card, clump, 0.05, preset, "clump"))
    log = (outcome.run_dir / "log.liggghts").read_text()
    template = clump.liggghts_template(card.density_kg_m3)
    mass = float(re.search(r"mass = ([0-9.eE+-]+),", log).group(1))
    moments = re.search(r"Principal moments of inertia_: ([^\n]+)", log).group(1)
    i = template.inertia_kg_m2
    tensor = np.array([[i[0], i[1], i[2]], [i[1], i[3], i[4]], [i[2], i[4], i[5]]])
    assert mass == pytest.approx(template.mass_kg, rel=1e-6)
    assert sorted(float(v) for v in moments.split(",")) == pytest.approx(
        sorted(np.linalg.eigvalsh(tensor)), rel=1e-5
    )
    assert not any("ntry" in w for w in outcome.result["engine"]["warnings"])
