"""Small builders shared by the tests."""

from __future__ import annotations

import numpy as np
from potatodem.materials import MaterialCard, youngs_modulus_from_shear
from potatodem.shapes import Clump, CutSolid


def study_card(restitution: float = 0.707, friction: float = 0.0) -> MaterialCard:
    """The study's potato (G 1.34 MPa, nu 0.35, 1200 kg/m3) on steel, one pair value each."""
    pairs = {
        prop: {("potato", "potato"): value, ("potato", "steel"): value, ("steel", "steel"): value}
        for prop, value in (
            ("restitution", restitution),
            ("friction", friction),
            ("rolling_friction", friction),
        )
    }
    return MaterialCard(
        density_kg_m3=1200.0,
        shear_modulus_pa=1.34e6,
        poisson_ratio={"potato": 0.35, "steel": 0.30},
        youngs_modulus_pa={"potato": youngs_modulus_from_shear(1.34e6, 0.35), "steel": 2e11},
        pairs=pairs,
    )


def one_sphere(radius_m: float) -> Clump:
    """A 'clump' of one sphere: the physics of a single sphere through the clump pipeline."""
    return Clump(
        centres_m=np.zeros((1, 3)),
        radii_m=np.array([radius_m]),
        faces=("skin",),
        solid=CutSolid((radius_m, radius_m, radius_m)),
    )
