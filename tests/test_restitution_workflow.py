"""The drop-test calibration's sweep logic, on a synthetic response (no LIGGGHTS)."""

from __future__ import annotations

import pytest
from potatodem.errors import PotatodemError
from potatodem.workflows.restitution import SweepPoint, bracket_sweep


class SphereLike:
    """Rebound = ratio * e^2 * drop height, the way one sphere behaves."""

    def __init__(self, ratio: float = 1.0):
        self.ratio = ratio
        self.calls: list[list[float]] = []

    def run(self, restitutions, height_m):
        self.calls.append([float(e) for e in restitutions])
        return [
            SweepPoint(float(e), self.ratio * e**2 * height_m * 1000, f"run{e:.4f}", {})
            for e in restitutions
        ]


def test_a_bracketing_sweep_is_used_as_it_is():
    campaign = SphereLike()
    notes: list[str] = []
    points, _, window = bracket_sweep(campaign, 0.68, 0.73, 5, 175.0, 0.35, notes)
    assert window == (0.68, 0.73) and not notes and len(campaign.calls) == 1
    assert min(p.rebound_mm for p in points) <= 175.0 <= max(p.rebound_mm for p in points)


def test_a_sweep_that_misses_is_widened_upward_and_says_so():
    campaign = SphereLike(ratio=0.7)  # a clump that damps more than a sphere
    notes: list[str] = []
    points, every, window = bracket_sweep(campaign, 0.684, 0.726, 5, 175.0, 0.35, notes)
    assert window[0] >= 0.726 and notes and "widening" in notes[0]
    assert min(p.rebound_mm for p in points) <= 175.0 <= max(p.rebound_mm for p in points)
    assert len(every) > len(points)


def test_a_sweep_that_misses_below_is_widened_downward():
    campaign = SphereLike(ratio=1.3)
    notes: list[str] = []
    _, _, window = bracket_sweep(campaign, 0.684, 0.726, 3, 175.0, 0.35, notes)
    assert window[1] <= 0.684 and notes


def test_a_measurement_no_coefficient_can_reach_is_a_clear_error():
    with pytest.raises(PotatodemError, match="cannot reach"):
        bracket_sweep(SphereLike(ratio=0.3), 0.684, 0.726, 3, 175.0, 0.35, [])
