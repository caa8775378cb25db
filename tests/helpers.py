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


def two_template_mix():
    """A 50 x 40 x 28 mm half tuber of 10 spheres (70 % of the number) and the same at 0.72."""
    from potatodem.shapes import fill_with_spheres, single_cut_normal
    from potatodem.shapes.build import encode_radii
    from potatodem.shapes.mix import ClumpMix, MixEntry, scaled

    cover = fill_with_spheres(single_cut_normal(0.05, 0.04, 0.028), 10, grid_points=12)
    clump = Clump(
        cover.centres_m, encode_radii(cover.radii_m, cover.faces), cover.faces, cover.solid
    )
    entries = (
        MixEntry("single_cut_normal", 1.0, 0.7, clump),
        MixEntry("single_cut_normal", 0.72, 0.3, scaled(clump, 0.72)),
    )
    return ClumpMix(entries, 1200.0)
