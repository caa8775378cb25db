"""The clump mix of a dataset: subtype proportions and size spread, as LIGGGHTS templates.

Each subtype's clump is built at its mean measured size; the measured spread of that
subtype's size becomes three size classes scaled by ``1 - k cv``, ``1`` and ``1 + k cv``
(equal numbers; ``k = sqrt(3/2)`` makes the classes' variance equal the measured one),
where ``cv`` is the coefficient of variation of the linear size, taken as one third of
the mass's (mass ~ size^3). LIGGGHTS's ``particledistribution/discrete`` wants mass
fractions, so number proportions are converted with each class's mass.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from potatodem.presets import Preset
from potatodem.shapes.build import build_clump, encode_radii
from potatodem.shapes.clump import TEMPLATE_TRIES, Clump
from potatodem.shapes.library import SUBTYPES, PieceSize

SIZE_CLASS_SPREAD = math.sqrt(1.5)
# LIGGGHTS wants a distinct prime above 10000 as the seed of every template
TEMPLATE_SEEDS = (
    15485863,
    15485867,
    32452843,
    32452867,
    49979687,
    49979693,
    67867967,
    67867979,
    86028121,
    86028157,
    104395301,
    104395303,
    122949823,
    122949829,
    141650939,
    141650963,
    160481183,
    160481219,
    179424673,
    179424691,
    198491317,
    198491329,
    217645177,
    217645199,
    236887691,
    236887699,
)


@dataclass(frozen=True)
class MixEntry:
    """One template of the mix: a subtype's clump at one size class."""

    subtype: str
    scale: float
    number_fraction: float
    clump: Clump  # already scaled

    @functools.cached_property
    def file_name(self) -> str:
        """``clump_<subtype>_<scale x 1000>_<digest of the spheres>.txt``: two entries of one
        subtype and scale but different spheres never share a template file."""
        digest = hashlib.sha256(
            np.ascontiguousarray(np.column_stack([self.clump.centres_m, self.clump.radii_m]))
            .astype("<f8")
            .tobytes()
        ).hexdigest()[:8]
        return f"clump_{self.subtype}_{round(self.scale * 1000):04d}_{digest}.txt"

    @functools.cached_property
    def volume_m3(self) -> float:
        """Volume of the sphere union (Monte Carlo, computed once)."""
        return float(self.clump.mass_properties(1.0)["clump"]["volume_m3"])


@dataclass(frozen=True)
class ClumpMix:
    entries: tuple[MixEntry, ...]
    density_kg_m3: float

    def mass_fractions(self) -> list[float]:
        masses = np.array([e.number_fraction * e.volume_m3 for e in self.entries])
        return (masses / masses.sum()).tolist()

    def proportions_by_subtype(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for e in self.entries:
            out[e.subtype] = out.get(e.subtype, 0.0) + e.number_fraction
        return out

    def liggghts_templates(self) -> list:
        """Each entry's clump as a deck gives it to LIGGGHTS (see ``Clump.liggghts_template``)."""
        return [e.clump.liggghts_template(self.density_kg_m3) for e in self.entries]

    def template_files(self) -> dict[str, str]:
        """The template file of each entry, centred on its clump's centre of mass."""
        return {
            e.file_name: "\n".join(t.lines) + "\n"
            for e, t in zip(self.entries, self.liggghts_templates(), strict=True)
        }

    def min_radius_m(self) -> float:
        return min(e.clump.min_radius_m for e in self.entries)

    def max_bounding_radius_m(self) -> float:
        """Largest reach of any clump from its centre of mass (an upper bound of LIGGGHTS's
        bounding radius)."""
        reach = []
        for e in self.entries:
            com = e.clump.mass_properties(1.0)["clump"]["com_m"]
            reach.append(
                float(np.max(np.linalg.norm(e.clump.centres_m - com, axis=1) + e.clump.radii_m))
            )
        return max(reach)

    def deck_context(self, distribution_seed: int = 1000003) -> dict:
        """Values for ``partials/clump_mix.j2``."""
        if len(self.entries) > len(TEMPLATE_SEEDS):
            raise ValueError("more templates than seeds")
        templates = [
            {
                "fix_id": f"tpl{i + 1}",
                "seed": TEMPLATE_SEEDS[i],
                "n_spheres": e.clump.n_spheres,
                "file": e.file_name,
                "type": i + 1,
                "mass_kg": template.mass_kg,
                "inertia_kg_m2": template.inertia_kg_m2,
            }
            for i, (e, template) in enumerate(
                zip(self.entries, self.liggghts_templates(), strict=True)
            )
        ]
        distribution: list = []
        for t, w in zip(templates, self.mass_fractions(), strict=True):
            distribution += [t["fix_id"], w]
        return {
            "templates": templates,
            "distribution": distribution,
            "n_templates": len(templates),
            "density_kg_m3": self.density_kg_m3,
            "template_tries": TEMPLATE_TRIES,
            "seed_mix": distribution_seed,
        }


def scaled(clump: Clump, factor: float) -> Clump:
    """The clump scaled about its frame origin, radii re-marked for the cut faces."""
    from dataclasses import replace as _replace

    from potatodem.shapes.solid import CutSolid

    solid = CutSolid(
        tuple(a * factor for a in clump.solid.semi_axes_m),
        tuple(_replace(c, offset_m=c.offset_m * factor) for c in clump.solid.cuts),
    )
    return Clump(
        clump.centres_m * factor,
        encode_radii(clump.radii_m * factor, clump.faces),
        clump.faces,
        solid,
    )


def build_mix(
    proportions: dict[str, float],
    sizes: dict[str, PieceSize],
    size_cv: dict[str, float],
    preset: Preset,
    density_kg_m3: float,
    size_classes: int = 3,
) -> ClumpMix:
    """Clumps for every subtype with a non-zero proportion, in ``size_classes`` sizes."""
    total = sum(proportions.values())
    entries = []
    for subtype in SUBTYPES:
        share = proportions.get(subtype, 0.0) / total
        if share <= 0:
            continue
        base = build_clump(
            subtype, sizes[subtype], preset.clump_spheres, grid_points=preset.clump_grid_points
        )
        cv = size_cv.get(subtype, 0.0)
        offsets = [0.0] if size_classes == 1 or cv <= 0 else np.linspace(-1, 1, size_classes)
        for offset in offsets:
            factor = 1.0 + float(offset) * SIZE_CLASS_SPREAD * cv
            entries.append(MixEntry(subtype, factor, share / len(offsets), scaled(base, factor)))
    return ClumpMix(tuple(entries), density_kg_m3)


def mix_from_dataset(
    dataset, preset: Preset, size_classes: int = 3, extra_size_spread: float = 0.0
) -> ClumpMix:
    """The dataset's mix: subtype proportions and sizes from its specimens table.

    Without a specimens table, the study's class split (``specimen_classes``) is spread
    evenly over each class's subtypes at the sizes of the dataset's ``[specimens.*]``.
    ``extra_size_spread``: a relative sd of size added (in quadrature) to every subtype's
    measured one, a bulk sample more varied than the measured specimens (the diagnosis
    catalogue's ``size_spread``).
    """
    from potatodem.intrinsic import measure_intrinsic
    from potatodem.workflows.common import specimen_size

    density = float(dataset.get("material.potato.density_kg_m3"))
    if "specimens" in dataset.recordings:
        table = measure_intrinsic(dataset)["subtypes"]
        proportions = {row["specimen"]: row["proportion"] for row in table}
        size_cv = {
            row["specimen"]: row["mass_g"]["sd"] / row["mass_g"]["mean"] / 3.0
            if row["mass_g"]["n"] > 1
            else 0.0
            for row in table
        }
    else:
        counts = dataset.recording("specimen_classes").table
        proportions = {}
        for _, row in counts.iterrows():
            names = [n for n, (faces, _) in SUBTYPES.items() if faces == int(row["cut_faces"])]
            for name in names:
                proportions[name] = float(row["count"]) / len(names)
        size_cv = {}
    if extra_size_spread:
        size_cv = {n: math.hypot(size_cv.get(n, 0.0), extra_size_spread) for n in proportions}
    sizes = {name: specimen_size(dataset, name)[0] for name in proportions}
    return build_mix(proportions, sizes, size_cv, preset, density, size_classes)
