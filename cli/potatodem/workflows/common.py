"""Pieces every calibration workflow shares: clumps from a dataset, the include file."""

from __future__ import annotations

import functools

import numpy as np

from potatodem import __version__, engine
from potatodem.materials import MaterialCard
from potatodem.presets import Preset
from potatodem.shapes import Clump, fill_with_spheres, single_cut_normal

SHAPE_BUILDERS = {"single_cut_normal": single_cut_normal}


@functools.lru_cache(maxsize=16)
def _clump(kind: str, dims_m: tuple[float, float, float], n_spheres: int, grid: int) -> Clump:
    return fill_with_spheres(SHAPE_BUILDERS[kind](*dims_m), n_spheres, grid_points=grid)


def clump_for_specimen(dataset, specimen: str, preset: Preset) -> tuple[Clump, dict]:
    """The clump of a dataset specimen at the preset's resolution, and what it is."""
    from potatodem.errors import PotatodemError

    if specimen not in SHAPE_BUILDERS:
        raise PotatodemError(
            f"no clump builder for specimen '{specimen}' (known: {', '.join(SHAPE_BUILDERS)})"
        )
    dims_mm = tuple(
        float(dataset.get(f"specimens.{specimen}.{k}"))
        for k in ("length_mm", "width_mm", "thickness_mm")
    )
    clump = _clump(
        specimen, tuple(d / 1000.0 for d in dims_mm), preset.clump_spheres, preset.clump_grid_points
    )
    props = clump.mass_properties(float(dataset.get("material.potato.density_kg_m3")))
    solid, union = props["solid"], props["clump"]
    inertia_error = np.diag(union["inertia_kg_m2"]) / np.diag(solid["inertia_kg_m2"]) - 1.0
    info = {
        "specimen": specimen,
        "dimensions_mm": dict(zip(("length", "width", "thickness"), dims_mm, strict=True)),
        "dimensions_assumed": any(
            dataset.is_assumed(f"specimens.{specimen}.{k}")
            for k in ("length_mm", "width_mm", "thickness_mm")
        ),
        "n_spheres": clump.n_spheres,
        "n_cut_face_spheres": clump.faces.count("cut"),
        "min_radius_mm": clump.min_radius_m * 1000,
        "max_radius_mm": float(clump.radii_m.max()) * 1000,
        "volume_solid_mm3": solid["volume_m3"] * 1e9,
        "volume_clump_mm3": union["volume_m3"] * 1e9,
        "volume_error": union["volume_m3"] / solid["volume_m3"] - 1.0,
        "mass_clump_g": union["mass_kg"] * 1000,
        "inertia_error_principal_diag": inertia_error.tolist(),
        "com_clump_frame_mm": (union["com_m"] * 1000).tolist(),
    }
    return clump, info


def material_card_text(
    card: MaterialCard, title: str, calibrated: list[tuple[str, float, str]]
) -> str:
    """A LIGGGHTS include file of the card, saying which values were calibrated here."""
    lines = [
        f"# {title}",
        f"# written by potatodem {__version__} for {engine.version()}",
        "# atom types: 1 potato, 2 steel; matrices are row-major over (potato, steel)",
    ]
    for name, value, how in calibrated:
        lines.append(f"# calibrated: {name} = {value:.4f} ({how})")
    lines.append("# other values: the dataset's [contact] table (see its assumptions)")
    body = engine.render("partials/materials.j2", {"n_types": 2, **card.deck_context()})
    return "\n".join(lines) + "\n" + body
