"""Cut-tuber geometry and multisphere clumps."""

from potatodem.shapes.clump import CUT_FACE, SKIN, Clump, fill_with_spheres
from potatodem.shapes.solid import Cut, CutSolid

__all__ = ["CUT_FACE", "SKIN", "Clump", "Cut", "CutSolid", "fill_with_spheres", "single_cut_normal"]


def single_cut_normal(length_m: float, width_m: float, thickness_m: float) -> CutSolid:
    """A normal single-cut piece: half an ellipsoid, cut face at z = 0 facing up.

    The measured length and width span the cut face; the thickness is the depth of the
    skin dome below it, so the ellipsoid's semi-axes are (L/2, W/2, T).
    """
    return CutSolid(
        semi_axes_m=(length_m / 2.0, width_m / 2.0, thickness_m),
        cuts=(Cut(normal=(0.0, 0.0, 1.0), offset_m=0.0),),
    )
