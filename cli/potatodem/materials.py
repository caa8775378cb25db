"""Material card: elastic constants per atom type, contact coefficients per type pair.

Atom types: 1 potato (skin), 2 steel, 3 potato flesh (cut-face spheres). The card renders
into every deck through the ``partials/materials.j2`` partial and is written as a LIGGGHTS
include file after a calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from potatodem.errors import PotatodemError
from potatodem.presets import MAX_TIME_STEP_FRACTION, MIN_STEPS_PER_CONTACT

ATOM_TYPES = ("potato", "steel", "flesh")
# Type 3 is the flesh of cut faces. Until a dataset gives flesh its own values (e.g. a
# later calibration of moist cut-face contacts), every flesh entry follows potato's.
FOLLOWS = {"flesh": "potato"}
PAIR_PROPERTIES = ("restitution", "friction", "rolling_friction")
# LIGGGHTS names of the pair properties
LIGGGHTS_PAIR_NAMES = {
    "restitution": "coefficientRestitution",
    "friction": "coefficientFriction",
    "rolling_friction": "coefficientRollingFriction",
}


def youngs_modulus_from_shear(shear_modulus_pa: float, poisson_ratio: float) -> float:
    """Isotropic elasticity: E = 2 G (1 + nu)."""
    return 2.0 * shear_modulus_pa * (1.0 + poisson_ratio)


def rayleigh_time_step(
    radius_m: float, density_kg_m3: float, shear_modulus_pa: float, poisson_ratio: float
) -> float:
    """Rayleigh time step T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766), seconds."""
    return (
        math.pi
        * radius_m
        * math.sqrt(density_kg_m3 / shear_modulus_pa)
        / (0.1631 * poisson_ratio + 0.8766)
    )


def hertz_contact_time(
    radius_m: float, mass_kg: float, effective_modulus_pa: float, impact_speed_m_s: float
) -> float:
    """Duration of an elastic Hertz impact, t = 2.87 (m*^2 / (R* E*^2 v))^(1/5), seconds."""
    return 2.87 * (mass_kg**2 / (radius_m * effective_modulus_pa**2 * impact_speed_m_s)) ** 0.2


def check_range(name: str, value: float, low: float, high: float, *, open_low=False) -> float:
    """Return ``value`` as float if it is a finite number in range, else raise one line."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise PotatodemError(f"{name} must be a number, got {value!r}") from None
    below = number <= low if open_low else number < low
    if not math.isfinite(number) or below or number > high:
        bracket = "(" if open_low else "["
        raise PotatodemError(f"{name} = {number:g} is outside {bracket}{low:g}, {high:g}]")
    return number


def _pair_key(a: str, b: str) -> tuple[str, str]:
    return tuple(sorted((a, b)))  # type: ignore[return-value]


_PAIR_LIMITS = {
    "restitution": (0.05, 1.0, True),
    "friction": (0.0, 10.0, False),
    "rolling_friction": (0.0, 10.0, False),
}


@dataclass(frozen=True)
class MaterialCard:
    density_kg_m3: float
    shear_modulus_pa: float
    poisson_ratio: dict[str, float]
    youngs_modulus_pa: dict[str, float]
    pairs: dict[str, dict[tuple[str, str], float]] = field(default_factory=dict)

    def pair(self, prop: str, a: str, b: str) -> float:
        """The coefficient of pair (a, b); a flesh entry not set follows potato's."""
        table = self.pairs[prop]
        key = _pair_key(a, b)
        if key in table:
            return table[key]
        return table[_pair_key(FOLLOWS.get(a, a), FOLLOWS.get(b, b))]

    def with_density(self, density_kg_m3: float) -> MaterialCard:
        """A copy with the potato density changed (e.g. the density a weighed mass implies)."""
        value = check_range("potato density (kg/m3)", density_kg_m3, 100.0, 5000.0)
        return self if value == self.density_kg_m3 else replace(self, density_kg_m3=value)

    def with_pair(self, prop: str, a: str, b: str, value: float) -> MaterialCard:
        """A copy with one pair coefficient changed (range-checked)."""
        low, high, open_low = _PAIR_LIMITS[prop]
        value = check_range(f"{a}-{b} {prop}", value, low, high, open_low=open_low)
        table = dict(self.pairs[prop])
        table[_pair_key(a, b)] = value
        return replace(self, pairs={**self.pairs, prop: table})

    def matrix(self, prop: str) -> list[float]:
        """Row-major symmetric matrix over ATOM_TYPES, as LIGGGHTS peratomtypepair wants."""
        return [self.pair(prop, a, b) for a in ATOM_TYPES for b in ATOM_TYPES]

    def per_type(self, values: dict[str, float]) -> list[float]:
        return [values.get(t, values.get(FOLLOWS.get(t, t))) for t in ATOM_TYPES]

    def deck_context(self) -> dict:
        """Values for ``partials/materials.j2``."""
        return {
            "n_types": len(ATOM_TYPES),
            "youngs_modulus": self.per_type(self.youngs_modulus_pa),
            "poisson_ratio": self.per_type(self.poisson_ratio),
            **{prop: self.matrix(prop) for prop in PAIR_PROPERTIES},
        }

    def time_step(
        self,
        min_radius_m: float,
        fraction: float,
        impact_speed_m_s: float | None = None,
        steps_per_contact: int = MIN_STEPS_PER_CONTACT,
    ) -> float:
        """Time step: ``fraction`` of the Rayleigh step of the smallest potato sphere, and
        short enough to resolve the fastest impact in ``steps_per_contact`` steps.

        A fast impact of a soft tuber lasts only a few Rayleigh steps (a 28 mm sphere at
        2.6 m/s: 2.2 ms, eight steps at 20 % of Rayleigh, and its rebound comes out 5 %
        low), so when ``impact_speed_m_s`` is given the Hertz contact time of the smallest
        sphere on steel and on another tuber also bounds the step.
        """
        check_range("time-step fraction of Rayleigh", fraction, 0.0, 1.0, open_low=True)
        if fraction > MAX_TIME_STEP_FRACTION:
            raise PotatodemError(
                f"time step of {fraction:.0%} of the Rayleigh step is above the "
                f"{MAX_TIME_STEP_FRACTION:.0%} limit: Hertz contacts would be under-resolved"
            )
        step = fraction * rayleigh_time_step(
            min_radius_m, self.density_kg_m3, self.shear_modulus_pa, self.poisson_ratio["potato"]
        )
        if impact_speed_m_s:
            step = min(step, self.contact_time(min_radius_m, impact_speed_m_s) / steps_per_contact)
        return step

    def contact_time(self, radius_m: float, impact_speed_m_s: float) -> float:
        """Shortest Hertz impact of a potato sphere of ``radius_m``: on steel or on potato."""
        mass = self.density_kg_m3 * 4.0 / 3.0 * math.pi * radius_m**3
        nu_p, nu_s = self.poisson_ratio["potato"], self.poisson_ratio["steel"]
        e_p, e_s = self.youngs_modulus_pa["potato"], self.youngs_modulus_pa["steel"]
        on_steel = 1.0 / ((1 - nu_p**2) / e_p + (1 - nu_s**2) / e_s)
        on_potato = 1.0 / (2 * (1 - nu_p**2) / e_p)
        return min(
            hertz_contact_time(radius_m, mass, on_steel, impact_speed_m_s),
            hertz_contact_time(radius_m / 2, mass / 2, on_potato, impact_speed_m_s),
        )


def card_from_dataset(dataset) -> MaterialCard:
    """The dataset's material card: measured potato, assumed steel, the contact table."""
    density = dataset.get("material.potato.density_kg_m3")
    shear = dataset.get("material.potato.shear_modulus_pa")
    nu_potato = dataset.get("material.potato.poisson_ratio")
    pairs = {}
    for prop in PAIR_PROPERTIES:
        pairs[prop] = {
            _pair_key("potato", "potato"): float(dataset.get(f"contact.potato_potato_{prop}")),
            _pair_key("potato", "steel"): float(dataset.get(f"contact.potato_steel_{prop}")),
            # steel never touches steel in these tests; LIGGGHTS still wants the entry
            _pair_key("steel", "steel"): float(dataset.get(f"contact.potato_steel_{prop}")),
        }
    card = MaterialCard(
        density_kg_m3=float(density),
        shear_modulus_pa=float(shear),
        poisson_ratio={
            "potato": float(nu_potato),
            "steel": float(dataset.get("material.steel.poisson_ratio")),
        },
        youngs_modulus_pa={
            "potato": youngs_modulus_from_shear(float(shear), float(nu_potato)),
            "steel": float(dataset.get("material.steel.youngs_modulus_pa")),
        },
        pairs=pairs,
    )
    for prop in PAIR_PROPERTIES:  # range-check every coefficient once
        for a, b in pairs[prop]:
            card.with_pair(prop, a, b, pairs[prop][(a, b)])
    return card


def flesh_cohesion(k_j_m3: float) -> float:
    """The cut-face cohesion energy density of the contact partial's ``cohesion sjkr``
    switch, range-checked (J/m3)."""
    return check_range("flesh cohesion energy density (J/m3)", k_j_m3, 0.0, 1e7)
