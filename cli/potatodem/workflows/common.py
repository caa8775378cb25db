"""Pieces every calibration workflow shares: clumps from a dataset, the include file."""

from __future__ import annotations

from potatodem import __version__, engine
from potatodem.errors import PotatodemError
from potatodem.intrinsic import intrinsic_overrides, measure_intrinsic
from potatodem.materials import MaterialCard
from potatodem.presets import Preset
from potatodem.shapes import Clump
from potatodem.shapes.build import build_clump
from potatodem.shapes.build import report as clump_report
from potatodem.shapes.library import SUBTYPES, PieceSize


def specimen_size(dataset, specimen: str) -> tuple[PieceSize, str]:
    """Mean dimensions of a subtype: from the specimens table when the dataset has one,
    else from its ``[specimens.<name>]`` table. Returns the size and where it came from."""
    if "specimens" in dataset.recordings:
        overrides = intrinsic_overrides(measure_intrinsic(dataset))
        key = f"specimens.{specimen}"
        if f"{key}.length_mm" in overrides:
            dims = [overrides[f"{key}.{k}"] for k in ("length_mm", "width_mm", "thickness_mm")]
            source = f"mean of the specimens table ({dataset.recording('specimens').path.name})"
            return PieceSize(*(float(d) / 1000.0 for d in dims)), source
    dims = [
        float(dataset.get(f"specimens.{specimen}.{k}"))
        for k in ("length_mm", "width_mm", "thickness_mm")
    ]
    return PieceSize(*(d / 1000.0 for d in dims)), f"dataset.toml [specimens.{specimen}]"


def _size_assumed(dataset, specimen: str, source: str) -> bool:
    if source.startswith("mean of the specimens table"):
        return dataset.is_assumed("tests.specimens.recording")
    return any(
        dataset.is_assumed(f"specimens.{specimen}.{k}")
        for k in ("length_mm", "width_mm", "thickness_mm")
    )


def clump_for_specimen(dataset, specimen: str, preset: Preset) -> tuple[Clump, dict]:
    """The library clump of a subtype at the preset's resolution, and what it is."""
    if specimen not in SUBTYPES:
        raise PotatodemError(
            f"'{specimen}' is not a cut-tuber subtype (known: {', '.join(SUBTYPES)})"
        )
    size, source = specimen_size(dataset, specimen)
    clump = build_clump(specimen, size, preset.clump_spheres, grid_points=preset.clump_grid_points)
    density = float(dataset.get("material.potato.density_kg_m3"))
    accuracy = clump_report(specimen, clump, density)
    props = clump.mass_properties(density)
    info = {
        "specimen": specimen,
        "dimensions_mm": {
            "length": size.length_m * 1000,
            "width": size.width_m * 1000,
            "thickness": size.thickness_m * 1000,
        },
        "dimensions_source": source,
        "dimensions_assumed": _size_assumed(dataset, specimen, source),
        "cut_geometry": "assumed: the subtype's cut planes (positions and angles) are "
        "potatodem's choice, the study shows pictures only (see potatodem.shapes.library)",
        **accuracy.to_dict(),
        "mass_clump_g": props["clump"]["mass_kg"] * 1000,
        "com_clump_frame_mm": (props["clump"]["com_m"] * 1000).tolist(),
    }
    return clump, info


def material_card_text(
    card: MaterialCard, title: str, calibrated: list[tuple[str, float, str]]
) -> str:
    """A LIGGGHTS include file of the card, saying which values were calibrated here."""
    lines = [
        f"# {title}",
        f"# written by potatodem {__version__} for {engine.version()}",
        "# atom types: 1 potato skin, 2 steel, 3 potato flesh (cut faces); matrices are "
        "row-major over (potato, steel, flesh)",
    ]
    for name, value, how in calibrated:
        lines.append(f"# calibrated: {name} = {value:.4f} ({how})")
    lines.append("# other values: the dataset's [contact] table (see its assumptions)")
    body = engine.render("partials/materials.j2", card.deck_context())
    return "\n".join(lines) + "\n" + body


def run_provenance(outcomes, store) -> dict:
    """The ``runs`` and ``engine`` entries of a calibration result.

    A run used twice in one command counts once, as ``reused`` only if this command did
    not compute it; LIGGGHTS process time counts only the runs computed here.
    """
    unique = {}
    for o in outcomes:  # the first use of a run says whether this invocation ran it
        unique.setdefault(o.run_dir.name, o)
    return {
        "runs": {
            "count": len(unique),
            "reused": sum(1 for o in unique.values() if o.reused),
            "hashes": sorted(unique),
            "store": str(store.root),
        },
        "engine": {
            "liggghts_version": engine.version(),
            "loop_time_s": sum(o.result["engine"]["loop_time_s"] for o in unique.values()),
            "process_wall_time_s": sum(
                o.result["engine"]["wall_time_s"] for o in unique.values() if not o.reused
            ),
            "warnings": sorted(
                {w for o in unique.values() for w in o.result["engine"]["warnings"]}
            ),
        },
    }
