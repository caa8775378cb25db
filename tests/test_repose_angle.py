"""The angle-of-repose extraction on piles and profiles of known angle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from potatodem.errors import PotatodemError
from potatodem.experiments.repose_angle import flank_angle, pile_angle


def cone_of_spheres(
    angle_deg: float,
    base_radius_m: float = 0.25,
    radius_m: float = 0.01,
    n: int = 6000,
    seed: int = 1,
):
    """Sphere tops scattered on and below a cone of the given angle (a settled pile)."""
    rng = np.random.default_rng(seed)
    r = base_radius_m * np.sqrt(rng.uniform(0, 1, n))
    theta = rng.uniform(0, 2 * math.pi, n)
    surface = (base_radius_m - r) * math.tan(math.radians(angle_deg))
    depth = rng.exponential(0.003, n)  # the surface layer: within a particle of the cone
    top = np.clip(surface - depth, 0.0, None) + radius_m * rng.uniform(0.0, 0.3, n)
    return r * np.cos(theta), r * np.sin(theta), top


@pytest.mark.parametrize("angle", [20.0, 30.0, 40.0])
def test_cones_of_20_30_and_40_degrees_read_within_half_a_degree(angle):
    x, y, top = cone_of_spheres(angle, n=20000)
    result = pile_angle(x, y, top, n_sectors=8)
    assert result["angle_deg"] == pytest.approx(angle, abs=0.5)
    assert result["pooled_angle_deg"] == pytest.approx(angle, abs=0.5)


def test_a_quarter_pile_is_read_over_its_arc_only():
    x, y, top = cone_of_spheres(30.0, n=20000)
    keep = (x >= 0) & (y >= 0)
    result = pile_angle(x[keep], y[keep], top[keep], n_sectors=4, arc_deg=(0.0, 90.0))
    assert result["sectors"] == 4
    assert result["angle_deg"] == pytest.approx(30.0, abs=0.7)


def test_a_pile_of_26_7_degrees_reads_26_7_within_its_interval():
    x, y, top = cone_of_spheres(26.7)
    result = pile_angle(x, y, top, n_sectors=8)
    assert result["angle_deg"] == pytest.approx(26.7, abs=0.7)
    lo, hi = result["interval_deg"]
    assert lo < result["angle_deg"] < hi and hi - lo < 2.0
    assert result["sectors"] == 8


def test_a_steeper_pile_reads_steeper():
    shallow = pile_angle(*cone_of_spheres(22.0))["angle_deg"]
    steep = pile_angle(*cone_of_spheres(34.0))["angle_deg"]
    assert steep - shallow == pytest.approx(12.0, abs=1.5)


def test_a_recorded_profile_uses_the_same_flank_rule():
    r = np.linspace(0.0, 0.2, 41)
    z = np.clip(0.1 - r * math.tan(math.radians(26.7)), 0.0, None)
    z[:4] = z[4]  # a rounded top, outside the flank
    fit = flank_angle(r, z)
    assert fit.angle_deg == pytest.approx(26.7, abs=0.05) and fit.r2 > 0.999


def test_a_profile_too_coarse_for_a_flank_is_a_clear_error():
    with pytest.raises(PotatodemError, match="flank"):
        flank_angle([0.0, 0.1], [0.05, 0.0])
