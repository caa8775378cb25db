"""Inter-tuber friction from the angle of repose: the study's DoE route and a sequential one.

The virtual test is :mod:`potatodem.experiments.repose` (cylinder lifting). Six contact
factors (``FACTORS``, the study's X1–X6) set the material card of a run; their ranges come
from the dataset (``tests.repose.factor_ranges``; the study's Table 3 is missing, so the
bundled ranges are assumptions). The response is the simulated angle of repose.

DoE route (``route="doe"``), as the study did it:

1. screen: 12-run Plackett–Burman on X1–X6, main effects, Pareto chart, ANOVA;
2. ascend: steepest path from the design centre over the three factors with the largest
   effects (the study: X2, X5, X6) toward the measured angle, the step that brackets it;
3. surface: 17-run Box–Behnken around that step, full quadratic, Design-Expert ANOVA;
4. optimise: the factor values on the fitted surface that give the measured angle with
   tuber–steel static friction held at ``tests.repose.held_tuber_steel_friction`` (the
   study: 0.445), and the curve of equivalent (static, rolling) pairs;
5. confirm: replicate runs at the optimum, their mean and interval against the target.

One angle cannot fix two coefficients, so the DoE result also carries the answer as a
region (``region``, :func:`region_block`): the likelihood region of (X5, X6) over the
surface's box given the measured angle's sd and n and the pile-to-pile scatter of the
replicate piles, the equivalence curve with its band, the combination the angle determines
and the one it leaves open; the card's pair is the one a stated rule picks (``card_rule``).

Sequential route (``route="sequential"``): a Gaussian-process model of the angle over the
inter-tuber static and rolling friction (the other factors held as in step 4), each next
run placed where the model is least sure whether the angle hits the target, until the
model's target point is stable within the tolerance; then the same confirmation.

Every run has its own LIGGGHTS seeds (run number): a pile's angle scatters from pile to
pile (about 2.5° at the quick preset), so replicated centre points carry real pure error.

Length: the study's DoE route (screening, steepest ascent, Box-Behnken) and the
sequential route share the pile campaign, the surrogates and the likelihood region.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from potatodem import __version__, engine
from potatodem.campaign import RunStore, execute, write_json_atomic, write_text_atomic
from potatodem.errors import DatasetError, PotatodemError
from potatodem.experiments import repose
from potatodem.experiments.repose_angle import pile_shape
from potatodem.fitting import doe, region
from potatodem.materials import MaterialCard, card_from_dataset, check_range, surface_of_test
from potatodem.plots import pareto_plot, region_plot
from potatodem.presets import Preset
from potatodem.shapes.mix import ClumpMix, mix_from_dataset
from potatodem.workflows.common import material_card_text, mix_mass_check, run_provenance

# the study's six contact factors: id → (name, card property, pair); "wall" is the surface
# the repose rig is made of (tests.repose.surface: the study's steel)
FACTORS = {
    "X1": ("tuber–steel restitution", "restitution", ("potato", "wall")),
    "X2": ("tuber–steel static friction", "friction", ("potato", "wall")),
    "X3": ("tuber–steel rolling friction", "rolling_friction", ("potato", "wall")),
    "X4": ("tuber–tuber restitution", "restitution", ("potato", "potato")),
    "X5": ("tuber–tuber static friction", "friction", ("potato", "potato")),
    "X6": ("tuber–tuber rolling friction", "rolling_friction", ("potato", "potato")),
}
CALIBRATED = ("X5", "X6")  # what this calibration writes into the card
HELD = "X2"  # held at the measured value in the optimisation, as the study does
STUDY_VALUES = {"X5": 0.453, "X6": 0.024, "angle_deg": 26.4, "error_percent": 1.27}
SURFACE_FACTORS = 3
SURFACE = ("X2", "X5", "X6")  # the study's Box-Behnken factors
# the direction in which a factor raises the angle of repose, for the ascent when the
# screen cannot tell (an assumption: friction steepens a pile, restitution flattens it)
PHYSICAL_SIGN = {"X1": -1, "X2": 1, "X3": 1, "X4": -1, "X5": 1, "X6": 1}
ASCENT_STEPS = 4  # path steps after the centre
ASCENT_STEP_FRACTION = 0.25  # of each factor's range per step
CONFIRM_SEED = 1000  # confirmation replicates take seeds from here
CONFIRM_MIN = 5  # pilot confirmation piles (the study: 3; a pile scatters by ~2°)
DEFAULT_PRECISION_DEG = 0.5  # the confirmation mean's 95 % half-width to aim for
CONFIDENCE = 0.95
SEQUENTIAL_SEED = 2000
SEQUENTIAL_START = 4  # initial runs of the sequential route (corners of a Latin square)
SEQUENTIAL_MAX = 16
SEQUENTIAL_TOLERANCE_DEG = 0.3
SEQUENTIAL_OBJECTS = ("to_unit", "gp", "angles")  # what the route returns beside its JSON
RESULT = "result.json"
CARD = "material-card.liggghts"
STAGES = ("screen", "ascend", "surface", "optimize", "confirm")


# Quick piles against the study's whole rig (the paper preset: 1000 clumps of 26 spheres)
# at one contact set, measured in LIGGGHTS by benchmarks/repose_scale.py (seeds 0-7 quick,
# 0-3 paper; the demo's calibrated X1-X4 and the card's pair X5 0.52, X6 0.0775). A
# calibration at quick carries this difference: its angle is the quarter rig's.
QUICK_VS_PAPER = {
    "measured_by": "benchmarks/repose_scale.py --quick-seeds 8 --paper-seeds 4",
    "factors": {"X1": 0.7876, "X2": 0.4367, "X3": 0.3198, "X4": 0.8599, "X5": 0.52, "X6": 0.0775},
    "quick_deg": {"mean": 25.14, "sd": 3.55, "piles": 8},
    "paper_deg": {"mean": 25.98, "sd": 2.26, "piles": 4},
    "difference_deg": 0.84,
    "interval_95_deg": [-2.97, 4.65],
    "welch_dof": 9.1,
    "wall_s_per_pile": {"quick": 40, "paper": 862},  # two piles at a time on 2 cores
}


def scale_check(preset_name: str) -> dict:
    """How the preset's rig stands for the study's, as measured: the quick-against-paper
    difference for quick, nothing to carry for paper, not measured for smoke."""
    if preset_name == "paper":
        return {"words": "the study's whole rig: no scale difference to carry"}
    if preset_name != "quick":
        return {
            "words": f"the {preset_name} rig against the study's is not measured: its angle "
            "is its own rig's, not the study's"
        }
    m = QUICK_VS_PAPER
    lo, hi = m["interval_95_deg"]
    q, w = m["quick_deg"], m["paper_deg"]
    inside = lo <= 0.0 <= hi
    return {
        **m,
        "words": (
            f"the study's whole rig (paper preset) piles {m['difference_deg']:+.2f}° "
            f"[{lo:+.2f}, {hi:+.2f}] (95 %, Welch) against this quarter rig at one contact set "
            f"({w['piles']} piles {w['mean']:.2f}° ± {w['sd']:.2f}° against {q['piles']} at "
            f"{q['mean']:.2f}° ± {q['sd']:.2f}°; {m['measured_by']}): "
            + (
                "not distinguishable from zero, so this calibration carries it as an "
                "uncertainty of the angle, not as a correction"
                if inside
                else "this calibration's angle is the quarter rig's; the paper rig's is "
                "that much different"
            )
        ),
    }


def factor_card(base: MaterialCard, values: dict[str, float]) -> MaterialCard:
    """``base`` with the factors in ``values`` (X1…X6 → coefficient) set."""
    card = base
    for name, value in values.items():
        if name not in FACTORS:
            raise PotatodemError(f"no contact factor '{name}' (factors: {', '.join(FACTORS)})")
        _, prop, (a, b) = FACTORS[name]
        if b == "wall":  # the wall never touches itself: keep that entry alike
            card = card.with_pair(prop, a, card.wall, float(value))
            card = card.with_pair(prop, card.wall, card.wall, float(value))
        else:
            card = card.with_pair(prop, a, b, float(value))
    return card


def factor_ranges(dataset) -> dict[str, tuple[float, float]]:
    """The screening's (low, high) per factor from ``tests.repose.factor_ranges``."""
    raw = dataset.get("tests.repose.factor_ranges")
    ranges = {}
    for name in FACTORS:
        if name not in raw:
            raise PotatodemError(f"{dataset.toml_path}: tests.repose.factor_ranges has no {name}")
        try:
            low, high = (float(v) for v in raw[name])
        except (TypeError, ValueError):
            raise PotatodemError(
                f"{dataset.toml_path}: tests.repose.factor_ranges.{name} must be [low, high]"
            ) from None
        limits = (0.05, 1.0) if FACTORS[name][1] == "restitution" else (0.0, 2.0)
        check_range(f"tests.repose.factor_ranges.{name} low", low, *limits)
        check_range(f"tests.repose.factor_ranges.{name} high", high, *limits)
        if not low < high:
            raise PotatodemError(
                f"{dataset.toml_path}: tests.repose.factor_ranges.{name} is empty ({low}, {high})"
            )
        ranges[name] = (low, high)
    return ranges


# the heap's recorded measures beside the angle (the recording's column -> the pile's
# field, :func:`potatodem.experiments.repose_angle.pile_shape`), used with the angle
HEAP_RESPONSES = {
    "collapse_time_s": ("collapse_s", "s"),
    "heap_height_mm": ("height_mm", "mm"),
    "runout_mm": ("runout_mm", "mm"),
}
ANGLE_COLUMN = "angle_of_repose_deg"


def _recorded(dataset, column: str) -> tuple[float, float | None, int]:
    """Mean, sd (None when not recorded) and count of one column of the repose recording,
    a row of means or a row per pile."""
    recording = dataset.recording("repose")
    table = recording.summary([], [column])
    if len(table) != 1:
        raise DatasetError(
            recording.path,
            f"the repose recording holds {len(table)} rows of means: give one (the heap's "
            "means over its piles) or a row per pile",
            recording.row_lines[1] if len(recording.row_lines) > 1 else None,
            column + "_mean",
        )
    row = table.iloc[0]
    mean = row[column + "_mean"]
    if pd.isna(mean):
        raise DatasetError(recording.path, "no value", recording.row_lines[0], column)
    sd = row[column + "_sd"]
    sd = None if pd.isna(sd) else float(sd)
    n = int(row["n"]) if not pd.isna(row["n"]) else 1
    return float(mean), sd, n


def measured_angle(dataset) -> tuple[float, float | None, int]:
    """Mean, sd (None when the recording has none) and count of the measured angle."""
    mean, sd, n = _recorded(dataset, ANGLE_COLUMN)
    check_range("measured angle of repose (deg)", mean, 0.0, 90.0, open_low=True)
    return mean, sd, n


def measured_heap(dataset) -> dict[str, dict]:
    """The heap's measures the recording holds beside the angle: per pile field, its
    column, unit, mean, sd and n. A measure without an sd is refused: without it the
    joint region has no width to give it."""
    recording = dataset.recording("repose")
    columns = set(recording.table.columns)
    out = {}
    for column, (field_name, unit) in HEAP_RESPONSES.items():
        if not {column, column + "_mean"} & columns:
            continue
        mean, sd, n = _recorded(dataset, column)
        if sd is None or not sd > 0:
            raise DatasetError(
                recording.path,
                f"{column} needs its sd over the piles (a positive {column}_sd, or a row per "
                "pile) to be weighed beside the angle",
                recording.row_lines[0],
                column + ("_sd" if column + "_sd" in columns else ""),
            )
        out[field_name] = {"column": column, "unit": unit, "mean": mean, "sd": sd, "n": n}
    return out


def factor_keys(dataset) -> dict[str, tuple[str, str | None]]:
    """Per factor, its dataset key and the results stage that calibrates it (None: this
    calibration does)."""
    surface = surface_of_test(dataset, "repose")
    return {
        "X1": (f"contact.potato_{surface}_restitution", "restitution-tuber-steel"),
        "X2": (f"contact.potato_{surface}_friction", "friction-sliding"),
        "X3": (f"contact.potato_{surface}_rolling_friction", "friction-rolling"),
        "X4": ("contact.potato_potato_restitution", "restitution-tuber-tuber"),
        "X5": ("contact.potato_potato_friction", None),
        "X6": ("contact.potato_potato_rolling_friction", None),
    }


def base_values(dataset, results_dir: Path | None) -> tuple[dict[str, float], dict[str, str]]:
    """Each factor's value outside the design: a calibrated result when one is in
    ``results_dir``, else the dataset's contact table; and where each came from."""
    surface = surface_of_test(dataset, "repose")
    values, sources = {}, {}
    for name, (key, stage) in factor_keys(dataset).items():
        values[name], sources[name] = float(dataset.get(key)), f"dataset {key}"
        path = Path(results_dir) / stage / RESULT if results_dir and stage else None
        if path and path.exists():
            try:
                found = json.loads(path.read_text())
                if found.get("status") == "out of reach":  # it determined no coefficient
                    continue
                value = float(found["calibrated"]["value"])
            except (ValueError, KeyError, TypeError, AttributeError):
                raise PotatodemError(f"{path}: no calibrated value in this result") from None
            # a tuber-surface result counts only for the surface the repose rig is made of
            if name in ("X4", "X5", "X6") or found.get("surface", "steel") == surface:
                values[name], sources[name] = value, f"calibrated, {path}"
    return values, sources


# the command that calibrates each factor the repose test holds outside its design
CALIBRATES = {
    "X1": "potatodem calibrate restitution --pair tuber-steel",
    "X2": "potatodem calibrate friction --mode sliding",
    "X3": "potatodem calibrate friction --mode rolling",
    "X4": "potatodem calibrate restitution --pair tuber-tuber",
}


def uncalibrated_lines(sources: dict[str, str], results_dir: Path | None) -> list[str]:
    """One line per factor taken from the dataset because ``results_dir`` holds no result
    of the stage that calibrates it: what is used instead, and the command that would
    calibrate it (nothing the results folder lacks is taken silently)."""
    out = []
    for name, command in CALIBRATES.items():
        source = sources.get(name, "")
        if source.startswith("dataset "):
            where = f" in {results_dir}" if results_dir else ""
            out.append(
                f"{name} ({FACTORS[name][0]}): no calibrated result{where}; the dataset's "
                f"{source.removeprefix('dataset ')} is used (`{command}` with the same --out "
                "calibrates it first)"
            )
    return out


def calibrated_values(dataset, results_dir: Path | None) -> tuple[dict[str, float], dict]:
    """The calibrated contact set for a validation: the repose calibration's confirmed
    point (all six factors) when ``results_dir`` has one, else :func:`base_values`; and
    where each value came from."""
    base, sources = base_values(dataset, results_dir)
    for folder in ("repose-doe", "repose-sequential"):
        path = Path(results_dir) / folder / RESULT if results_dir else None
        if path and path.exists():
            try:
                point = json.loads(path.read_text())["confirm"]["point"]
                values = {n: float(point[n]) for n in FACTORS}
            except (ValueError, KeyError, TypeError):
                raise PotatodemError(f"{path}: no confirmed point in this result") from None
            return values, {n: f"calibrated, {path}" for n in FACTORS}
    return base, sources


def repose_mix(dataset, preset: Preset) -> ClumpMix:
    """The dataset's clump mix at the preset's bulk resolution (``repose_clump_spheres``)."""
    from dataclasses import replace

    return mix_from_dataset(dataset, replace(preset, clump_spheres=preset.repose_clump_spheres))


@dataclass
class ReposeRig:
    """One repose rig: base card, mix, geometry and preset; a spec per factor set and seed."""

    base: MaterialCard
    mix: ClumpMix
    geometry: repose.ReposeGeometry
    preset: Preset

    @classmethod
    def from_dataset(cls, dataset, preset: Preset, base_values: dict[str, float]) -> ReposeRig:
        card = card_from_dataset(dataset, surface_of_test(dataset, "repose"))
        card = factor_card(card, base_values)
        mix = repose_mix(dataset, preset)
        return cls(card, mix, repose.ReposeGeometry.from_preset(preset, dataset), preset)

    def spec(self, values: dict[str, float], seed: int, label: str):
        card = factor_card(self.base, values)
        return repose.repose_spec(card, self.mix, self.geometry, self.preset, label, seed=seed)


@dataclass
class ReposeCampaign:
    """Repose runs through the run store; every run's factor values, seed and angle."""

    store: RunStore
    rig: ReposeRig
    workers: int = 1
    report: Callable[[str], None] = lambda line: None
    outcomes: list = field(default_factory=list)
    log: list = field(default_factory=list)

    def angles(self, points: list[dict[str, float]], seeds: list[int], stage: str) -> np.ndarray:
        """The angle of each (point, seed) pair, in order; a pile without a flank fails."""
        specs = [
            self.rig.spec(p, s, f"repose {stage} {k + 1}")
            for k, (p, s) in enumerate(zip(points, seeds, strict=True))
        ]
        outcomes = execute(self.store, specs, self.workers, self.report)
        self.outcomes.extend(outcomes)
        out = []
        for point, seed, o in zip(points, seeds, outcomes, strict=True):
            obs = o.result["observables"]
            angle = float(obs["angle_deg"])
            if not math.isfinite(angle):
                raise PotatodemError(
                    f"repose {stage}: no angle from run {o.run_dir.name} "
                    f"({obs['angle'].get('error', 'no flank')})"
                )
            shape = pile_shape(obs, o.run_dir)
            heap = {f: shape[f] for f, _ in HEAP_RESPONSES.values()}
            self.log.append(
                {
                    "stage": stage,
                    **point,
                    "seed": seed,
                    "angle_deg": angle,
                    **heap,
                    "run": o.run_dir.name,
                }
            )
            out.append(angle)
        return np.array(out)


def _design_points(design: pd.DataFrame, names, fixed: dict[str, float]) -> list[dict]:
    return [{**fixed, **{n: float(row[n]) for n in names}} for _, row in design.iterrows()]


def screen_stage(campaign: ReposeCampaign, ranges, base, seed0: int = 0) -> dict:
    """Plackett–Burman on the six factors; the response is the simulated angle."""
    design = doe.plackett_burman(ranges)
    points = _design_points(design, list(ranges), base)
    angles = campaign.angles(points, [seed0 + k for k in range(len(points))], "screen")
    result = doe.screen(design, angles)
    design = design.assign(angle_deg=angles)
    return {"design": design, "screening": result, "angles": angles}


def ascent_stage(
    campaign: ReposeCampaign, screening, ranges, base, target: float, seed0: int = 100
) -> dict:
    """The steepest path from the design centre over the surface factors (X2, X5, X6).

    The surface takes the study's three factors whatever the screen ranks first, since X5
    and X6 are what this calibration writes and X2 is held in the optimisation; the result
    says whether the screen's three largest effects are the same three. X2 is measured
    (the tilting plane), so the path keeps it at the centre of its range, where the
    surface's box then contains the held value. A factor moves along its screening
    effect's sign when that effect is significant (p < 0.05), else along its physical
    sign (``PHYSICAL_SIGN``: friction steepens a pile, restitution flattens it), since an
    insignificant effect's sign is the pile-to-pile scatter's.
    """
    table = screening.effects
    effects = table["effect"]
    largest = list(effects.abs().sort_values(ascending=False).index[:SURFACE_FACTORS])
    chosen = list(SURFACE)
    centre = {n: 0.5 * (ranges[n][0] + ranges[n][1]) for n in chosen}
    step = {n: ASCENT_STEP_FRACTION * (ranges[n][1] - ranges[n][0]) for n in chosen}
    path_step = {n: 0.0 if n == HELD else step[n] for n in chosen}
    direction, signs_from = {}, {}
    for n in chosen:
        if bool(table.loc[n, "significant_05"]):
            direction[n], signs_from[n] = float(effects[n]), "screen (significant)"
        else:
            direction[n], signs_from[n] = (
                float(PHYSICAL_SIGN[n]),
                "physical sign (screen not significant)",
            )
    centre_response = float(screening.mean)
    path = doe.steepest_ascent(
        direction, chosen, centre, path_step, target, centre_response, ASCENT_STEPS
    )
    fixed = {n: v for n, v in base.items() if n not in chosen}
    points = _design_points(path, chosen, fixed)
    angles = campaign.angles(points, [seed0 + k for k in range(len(points))], "ascend")
    try:
        found = doe.bracket(path, angles, target)
        k = found["steps"][int(np.argmin([abs(r - target) for r in found["responses"]]))]
        note = f"steps {found['steps'][0]} and {found['steps'][1]} bracket {target:g}°"
    except PotatodemError:
        found = None
        k = path.index[int(np.argmin(np.abs(angles - target)))]
        note = f"the path does not bracket {target:g}°: the step nearest to it is taken"
    chosen_point = path.loc[k].to_dict()
    return {
        "factors": chosen,
        "largest_effects": largest,
        "screen_agrees": sorted(largest) == sorted(chosen),
        "significant": screening.significant,
        "path": path.assign(angle_deg=angles),
        "bracket": found,
        "centre_step": int(k),
        "centre": chosen_point,
        "step": step,
        "direction_from": signs_from,
        "note": note,
    }


def surface_levels(ascent: dict, ranges) -> dict[str, tuple[float, float, float]]:
    """Box–Behnken levels: the chosen step ± one step, kept inside the factor ranges."""
    levels = {}
    for n in ascent["factors"]:
        half = ascent["step"][n]
        low, high = ranges[n]
        centre = min(max(ascent["centre"][n], low + half), high - half)
        levels[n] = (centre - half, centre, centre + half)
    return levels


def surface_stage(campaign: ReposeCampaign, levels, base, seed0: int = 200) -> dict:
    design = doe.box_behnken(levels)
    names = list(levels)
    fixed = {n: v for n, v in base.items() if n not in names}
    points = _design_points(design, names, fixed)
    angles = campaign.angles(points, [seed0 + k for k in range(len(points))], "surface")
    model = doe.QuadraticRSM(factors=levels).fit(design[names], angles)
    return {"design": design.assign(angle_deg=angles), "model": model, "fixed": fixed}


def all_piles_surface(
    log: list[dict], levels, fixed: dict[str, float], response: str = "angle_deg"
) -> tuple:
    """The quadratic refitted to every pile of ``log`` inside the surface's box (the other
    factors at ``fixed``): the Box–Behnken piles, the ascent steps that fall in the box and
    the confirmation piles, each pile a replicate observation of its point. Returns the
    model and its record: the piles by stage, the ANOVA with the lack-of-fit test against
    the replicates' pure error, the fit statistics and what they say in words."""
    names = list(levels)
    rows = []
    for row in log:
        if any(abs(float(row[n]) - float(v)) > 1e-9 for n, v in fixed.items()):
            continue
        inside = all(levels[n][0] - 1e-9 <= float(row[n]) <= levels[n][2] + 1e-9 for n in names)
        if inside:
            rows.append(row)
    frame = pd.DataFrame(rows)
    frame = frame[np.isfinite(frame[response].astype(float))]
    model = doe.QuadraticRSM(factors=levels).fit(frame[names], frame[response].to_numpy())
    anova = model.anova_
    record = {
        "piles": len(frame),
        "by_stage": {k: int(v) for k, v in frame["stage"].value_counts().items()},
        "anova": anova.reset_index().to_dict(orient="records"),
        "fit": {
            "std_dev": model.std_dev_,
            "r2": model.r2_,
            "adj_r2": model.adj_r2_,
            "pred_r2": model.pred_r2_,
            "adeq_precision": model.adeq_precision_,
        },
        "coded_equation": model.equation("AoR"),
        "words": [],
    }
    if "Pure Error" in anova.index:
        pe, lof = anova.loc["Pure Error"], anova.loc["Lack of Fit"]
        record["pure_error"] = {"sd_deg": float(np.sqrt(pe["mean_square"])), "df": int(pe["df"])}
        record["lack_of_fit"] = {"F": float(lof["F"]), "p": float(lof["p"]), "df": int(lof["df"])}
        if lof["p"] < 0.05:
            record["words"].append(
                f"the quadratic misses the angle's shape beyond the pile scatter (lack of fit "
                f"p = {lof['p']:.3g}): the region leans on a surface the piles reject"
            )
        else:
            record["words"].append(
                f"no lack of fit (p = {lof['p']:.3g}): the quadratic's residuals are as large "
                f"as the pile-to-pile scatter of the replicates (pure-error sd "
                f"{record['pure_error']['sd_deg']:.2f}° over {record['pure_error']['df']} df)"
            )
    else:
        record["words"].append("no replicated point inside the box: no lack-of-fit test")
    model_row = anova.loc["Model"]
    record["model_p"] = float(model_row["p"])
    return model, record


def optimise_stage(surface: dict, target: float, held: dict[str, float]) -> dict:
    model = surface["model"]
    fixed = {n: v for n, v in held.items() if n in model.factor_names_}
    try:
        solution = doe.optimise_to_target(model, target, fixed=fixed)
    except PotatodemError as exc:  # the box misses the target: its nearest point, said so
        solution = _nearest_point(model, target, fixed)
        solution["note"] = f"{exc}; the design point nearest to it is taken"
        solution["reached"] = False
    else:
        solution["reached"] = True
    return {**solution, "fixed": fixed}


def _nearest_point(model, target: float, fixed: dict[str, float]) -> dict:
    names = model.factor_names_
    levels = dict(model.factors)
    free = [n for n in names if n not in fixed]
    axes = [np.linspace(levels[n][0], levels[n][2], 41) for n in free]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(free), -1).T
    rows = np.array([[fixed[n] if n in fixed else g[free.index(n)] for n in names] for g in grid])
    predicted = model.predict(rows)
    k = int(np.argmin(np.abs(predicted - target)))
    values = {n: float(rows[k, j]) for j, n in enumerate(names)}
    return {"values": values, "predicted": float(predicted[k]), "free": free,
            "solution_curve": None}  # fmt: skip


def confirmation_size(sd_deg: float, df: int, precision_deg: float, pilot: int, cap: int) -> dict:
    """How many confirmation piles give the mean to ``precision_deg`` at 95 %.

    n = ceil((t·s / precision)²), with s the pile-to-pile sd estimated from replicate piles
    (``df`` degrees of freedom) and t the two-sided 95 % quantile of Student's t at that df
    (Stein's two-stage rule: the pilot piles are part of the n); at least ``pilot``, at most
    ``cap``. Without a finite s (no replicates) the pilot is all there is.
    """
    check_range("confirmation precision (deg)", precision_deg, 0.0, 90.0, open_low=True)
    if cap < 2:
        raise PotatodemError(f"the confirmation cap must be 2 piles or more, not {cap}")
    pilot = min(pilot, cap)
    if df < 1 or not math.isfinite(sd_deg):
        t, needed = float("nan"), pilot
    else:
        t = float(stats.t.ppf(1.0 - (1.0 - CONFIDENCE) / 2.0, df))
        needed = max(1, math.ceil((t * sd_deg / precision_deg) ** 2))
    return {
        "precision_deg": precision_deg,
        "confidence": CONFIDENCE,
        "sd_deg": sd_deg,
        "df": int(df),
        "t": t,
        "needed": int(needed),
        "pilot": int(pilot),
        "cap": int(cap),
        "n": int(min(max(needed, pilot), cap)),
        "capped": bool(needed > cap),
        "rule": (
            f"n = ceil((t·s/{precision_deg:g}°)²) piles, s the pile-to-pile sd pooled over "
            f"the replicate piles ({df} df) after {pilot} pilot piles, t Student's "
            f"two-sided {CONFIDENCE * 100:g} % quantile at that df; at least the {pilot} pilot "
            f"piles, at most {cap} (the cap)"
        ),
    }


def confirm_stage(
    campaign: ReposeCampaign,
    point: dict[str, float],
    target: float,
    n: int | None = None,
    precision_deg: float = DEFAULT_PRECISION_DEG,
    cap: int = 20,
    stage="confirm",
) -> dict:
    """Replicate piles at ``point``: ``n`` of them when given, else as many as
    :func:`confirmation_size` asks for after ``CONFIRM_MIN`` pilot piles (the scatter
    pooled over every replicated point of the campaign so far); the mean, its interval and
    the precision reached (the interval's half-width) against ``precision_deg``."""
    pilot = n if n is not None else min(CONFIRM_MIN, cap)
    angles = campaign.angles([point] * pilot, [CONFIRM_SEED + k for k in range(pilot)], stage)
    if n is None:
        scatter = pile_scatter(campaign.log)
        size = confirmation_size(scatter["sd_deg"], scatter["df"], precision_deg, pilot, cap)
        more = size["n"] - pilot
        if more > 0:
            seeds = [CONFIRM_SEED + pilot + k for k in range(more)]
            angles = np.concatenate([angles, campaign.angles([point] * more, seeds, stage)])
    else:
        size = {
            "precision_deg": precision_deg,
            "confidence": CONFIDENCE,
            "n": n,
            "rule": f"{n} piles, as asked (--confirm): the precision is not sized",
        }
    n = len(angles)
    mean = float(angles.mean())
    sd = float(angles.std(ddof=1)) if n > 1 else float("nan")
    half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else float("nan")
    size["reached_deg"] = half
    size["reached"] = bool(half <= precision_deg)
    return {
        "size": size,
        "point": point,
        "angles_deg": angles.tolist(),
        "mean_deg": mean,
        "sd_deg": sd,
        "interval_deg": [mean - half, mean + half],
        "error_deg": mean - target,
        "relative_error_percent": 100.0 * abs(mean - target) / target,
        "target_inside_interval": bool(mean - half <= target <= mean + half) if n > 1 else None,
        "within_study_error": bool(
            100.0 * abs(mean - target) / target <= STUDY_VALUES["error_percent"]
        ),
    }


def factor_intervals(model, point: dict, names, half_width_deg: float) -> dict:
    """Per calibrated factor (others at ``point``), the values whose predicted angle lies
    within ``half_width_deg`` of the prediction at ``point``: the factor's interval."""
    out = {}
    levels = dict(model.factors)
    centre = float(model.predict(np.array([[point[n] for n in model.factor_names_]]))[0])
    for name in names:
        if name not in levels:
            continue
        grid = np.linspace(levels[name][0], levels[name][2], 401)
        rows = np.array([[g if n == name else point[n] for n in model.factor_names_] for g in grid])
        inside = np.abs(model.predict(rows) - centre) <= half_width_deg
        out[name] = [float(grid[inside].min()), float(grid[inside].max())] if inside.any() else None
    return out


# -- the answer as a region ----------------------------------------------------------------

RULE_CURVE = (
    "the point of the equivalence curve nearest the surface's design centre in coded units, "
    "{held}: the study's optimisation of the fitted surface to the measured angle"
)
RULE_NEAREST = (
    "the surface does not reach the measured angle inside its box: the point of a 41 × 41 "
    "grid over the box whose predicted angle is nearest to it, {held}"
)
RULE_SEQUENTIAL = (
    "the point of the Gaussian-process model's target level (predicted angle within "
    f"{SEQUENTIAL_TOLERANCE_DEG:g}° of the measured one) nearest the middle of the factor ranges"
)
PROFILE_POINTS = 21  # values of each held surface factor in the profile over its box


def card_rule(result: dict) -> str:
    """The stated rule that picked the card's pair out of the equivalent ones."""
    if result.get("joint_choice"):
        return result["joint_choice"]["rule"]
    if result["route"] != "doe":
        return RULE_SEQUENTIAL
    held = ", ".join(f"{n} held at {v:g}" for n, v in result["optimise"]["fixed"].items())
    rule = RULE_CURVE if result["optimise"]["reached"] else RULE_NEAREST
    return rule.format(held=held or "no factor held")


def pile_scatter(log: list[dict]) -> dict:
    """The pile-to-pile scatter from the replicate piles of the log (runs at the same six
    factor values, other seeds): pooled sd, its df, and the groups it pools."""
    groups: dict[tuple, list[dict]] = {}
    for row in log:
        groups.setdefault(tuple(round(float(row[n]), 9) for n in FACTORS), []).append(row)
    replicated = [g for g in groups.values() if len(g) > 1]
    sd, df = region.pooled_sd([[r["angle_deg"] for r in g] for g in replicated])
    return {
        "sd_deg": sd,
        "df": df,
        "groups": [
            {
                "stages": sorted({r["stage"] for r in g}),
                "n": len(g),
                "mean_deg": float(np.mean([r["angle_deg"] for r in g])),
                "sd_deg": float(np.std([r["angle_deg"] for r in g], ddof=1)),
                **{n: float(g[0][n]) for n in CALIBRATED},
            }
            for g in replicated
        ],
    }


@dataclass
class Surrogate:
    """What the region needs of a fitted model of the angle over (X5, X6): ``predictor``
    takes the held factors' values and gives a :data:`region.Predict` over (X5, X6)
    pairs; ``box`` the (X5, X6) box it was fitted over; ``held`` the held factors' values
    and ``held_box`` their (low, high) for the profile; ``residual_sd`` the model's noise
    sd; ``notes`` what the region assumes of this model."""

    predictor: Callable[[dict[str, float]], region.Predict]
    box: dict[str, tuple[float, float]]
    held: dict[str, float]
    held_box: dict[str, tuple[float, float]]
    residual_sd: float
    notes: list[str]


def surface_surrogate(model, held: dict[str, float]) -> Surrogate:
    """The Box–Behnken quadratic as a surrogate, the surface factors other than X5 and X6
    at ``held``; se_pred is its standard error of the mean prediction."""
    names = model.factor_names_
    levels = dict(model.factors)

    def predictor(values: dict[str, float]):
        def predict(pairs: np.ndarray):
            rows = np.empty((len(pairs), len(names)))
            for j, n in enumerate(names):
                rows[:, j] = pairs[:, CALIBRATED.index(n)] if n in CALIBRATED else values[n]
            return model.predict(rows), model.predict_se(rows)

        return predict

    others = [n for n in names if n not in CALIBRATED]
    return Surrogate(
        predictor,
        {n: (levels[n][0], levels[n][2]) for n in CALIBRATED},
        {n: float(held[n]) for n in others},
        {n: (levels[n][0], levels[n][2]) for n in others},
        float(model.std_dev_),
        [
            "the region is drawn over the Box–Behnken box, where the quadratic was fitted; "
            "outside it the surface is an extrapolation",
            f"{region.Z95:g} is the normal 95 % quantile (the surface's residual has "
            f"{model.residual_df_} df)",
        ],
    )


def gp_surrogate(gp, y: np.ndarray, ranges) -> Surrogate:
    """The sequential route's Gaussian process over (X5, X6) as a surrogate; se_pred is its
    latent sd (the predictive sd without the fitted pile noise)."""
    lo = np.array([ranges[n][0] for n in CALIBRATED])
    hi = np.array([ranges[n][1] for n in CALIBRATED])

    def predictor(values: dict[str, float]):
        def predict(pairs: np.ndarray):
            return _gp_latent(gp, (np.asarray(pairs) - lo) / (hi - lo), y)

        return predict

    return Surrogate(
        predictor,
        {n: tuple(ranges[n]) for n in CALIBRATED},
        {},
        {},
        math.sqrt(_gp_noise(gp, y)),
        [
            "the region is drawn over the factor ranges the Gaussian process was fitted "
            "over; its latent sd (the predictive sd without the fitted pile noise) stands "
            "for se_pred",
            f"{region.Z95:g} is the normal 95 % quantile",
        ],
    )


def measured_angle_sd(target: dict, scatter: dict, residual_sd: float) -> tuple[dict, list]:
    """The measured angle with the sd it is weighed by, and the assumptions that sd rests
    on: the recording's; without one, the simulated pile-to-pile sd of the replicate piles
    (``scatter``, :func:`pile_scatter`); without replicates, the model's residual sd."""
    assumptions = []
    if target["sd_deg"] is not None:
        sd, sd_source = float(target["sd_deg"]), "the recording"
    elif math.isfinite(scatter["sd_deg"]):
        sd, sd_source = scatter["sd_deg"], "assumed: the simulated pile-to-pile sd"
        assumptions.append(
            "the recording gives no sd of the measured angle: the laboratory's pile-to-pile sd "
            f"is taken equal to the simulated one ({sd:.2f}°, pooled over {scatter['df']} df "
            "of replicate piles)"
        )
    else:
        sd, sd_source = residual_sd, "assumed: the model's residual sd"
        assumptions.append(
            "the recording gives no sd of the measured angle and no pile was replicated: the "
            f"laboratory's pile-to-pile sd is taken equal to the model's residual sd ({sd:.2f}°)"
        )
    measured = {
        "angle_deg": target["angle_deg"],
        "sd_deg": sd,
        "sd_source": sd_source,
        "n": int(target["n"]),
    }
    return measured, assumptions


def region_block(surrogate: Surrogate, point: dict, result: dict, log: list[dict]) -> dict:
    """The likelihood region of (X5, X6) over the surrogate's box, its equivalence curve
    and band, the combination the measured angle determines at ``point`` (the card's pair),
    the profile over the held factors, and the card's pair with the rule that chose it.

    The measured angle's sd comes from the dataset; without one it is taken equal to the
    simulated pile-to-pile sd of the replicate piles in ``log`` (an assumption, said so in
    ``assumptions``).
    """
    box, others = surrogate.box, surrogate.held
    target = result["target"]
    scatter = pile_scatter(log)
    measured, assumptions = measured_angle_sd(target, scatter, surrogate.residual_sd)
    sd = measured["sd_deg"]
    n_measured = int(target["n"])
    predictor = surrogate.predictor

    point = {n: float(point[n]) for n in CALIBRATED}
    variance = sd**2 / n_measured
    block = region.likelihood_region(predictor(others), box, target["angle_deg"], variance, point)
    block["held"] = others
    block["measured"] = measured
    block["pile_scatter"] = scatter
    block["model_residual_sd_deg"] = surrogate.residual_sd
    levels = surrogate.held_box
    if others:  # the held factors free over their box: the region's union
        axes = [np.linspace(*levels[n], PROFILE_POINTS) for n in others]
        union = None
        for combo in itertools.product(*axes):
            values = dict(zip(others, combo, strict=True))
            inside = region.inside_mask(predictor(values), box, target["angle_deg"], variance)
            union = inside if union is None else union | inside
        grid = region.grid_points(box)
        block["profile"] = {
            "free": {n: list(levels[n]) for n in others},
            "fraction_of_box": float(union.mean()),
            "extent": {
                n: [float(grid[union, k].min()), float(grid[union, k].max())]
                for k, n in enumerate(CALIBRATED)
            }
            if union.any()
            else None,
            "note": "the pairs inside the band for some value of "
            + ", ".join(f"{n} in [{levels[n][0]:g}, {levels[n][1]:g}]" for n in others)
            + " (the held factors let free over the surface's box)",
        }
    z = (block["at_point"]["predicted_deg"] - target["angle_deg"]) / (
        block["at_point"]["half_width_deg"] / block["z"]
    )
    block["card"] = {
        **point,
        "rule": card_rule(result),
        "predicted_deg": block["at_point"]["predicted_deg"],
        "inside_region": bool(abs(z) <= block["z"]),
    }
    conf = result.get("confirm")
    if conf and len(conf["angles_deg"]) > 1:
        se = block["at_point"]["se_pred_deg"]
        both = math.hypot(se, conf["sd_deg"] / math.sqrt(len(conf["angles_deg"])))
        miss = conf["mean_deg"] - block["at_point"]["predicted_deg"]
        block["confirmation_check"] = {
            "mean_deg": conf["mean_deg"],
            "predicted_deg": block["at_point"]["predicted_deg"],
            "difference_deg": miss,
            "se_deg": both,
            "consistent": bool(abs(miss) <= block["z"] * both),
        }
        if not block["confirmation_check"]["consistent"]:
            block["words"].append(
                f"the confirmation piles ({conf['mean_deg']:.2f}°) miss the model's prediction "
                f"at the card's pair ({block['at_point']['predicted_deg']:.2f}°) by more than "
                f"{block['z']:g}·σ (σ {both:.2f}°): the model is biased there, and the region "
                "around it is only as good as the model"
            )
    block["words"].append(
        f"the card's pair X5 {point['X5']:.4f}, X6 {point['X6']:.4f}: " + block["card"]["rule"]
    )
    block["assumptions"] = assumptions + surrogate.notes
    return block


# -- the angle and the heap's measures together -------------------------------------------

RULE_JOINT = (
    "the pair of the box that best reproduces the recorded angle and {heap} together "
    "(least chi² on the fitted models)"
)


def heap_surrogates(
    log: list[dict], levels, fixed: dict[str, float], held: dict[str, float], heap: dict
) -> dict:
    """Per recorded heap measure, the Box–Behnken quadratic refitted to every pile of
    ``log`` inside the box with the factors outside it at ``fixed`` (as for the angle), as
    a surrogate with the surface's other factors at ``held``."""
    out = {}
    for field_name in heap:
        model, _ = all_piles_surface(log, levels, fixed, response=field_name)
        out[field_name] = surface_surrogate(model, held)
    return out


def gp_heap_surrogates(log: list[dict], ranges, heap: dict) -> dict:
    """Per recorded heap measure, a Gaussian process over (X5, X6) fitted to every pile of
    ``log`` (the sequential runs and the confirmation), as a surrogate."""
    lo = np.array([ranges[n][0] for n in CALIBRATED])
    hi = np.array([ranges[n][1] for n in CALIBRATED])
    out = {}
    for field_name in heap:
        rows = [r for r in log if math.isfinite(float(r.get(field_name, float("nan"))))]
        X = (np.array([[r[n] for n in CALIBRATED] for r in rows]) - lo) / (hi - lo)
        y = np.array([float(r[field_name]) for r in rows])
        out[field_name] = gp_surrogate(_gp(X, y), y, ranges)
    return out


def joint_block(angle: Surrogate, heap_models: dict, heap: dict, measured_angle: dict) -> dict:
    """The pairs consistent with the recorded angle and heap measures together
    (:func:`region.joint_region`) over the angle surrogate's box, the held factors at their
    values; ``measured_angle`` is the angle region's ``measured`` (its sd and n)."""
    predicts = {"angle_deg": angle.predictor(angle.held)}
    targets = {
        "angle_deg": (
            measured_angle["angle_deg"],
            measured_angle["sd_deg"] ** 2 / measured_angle["n"],
        )
    }
    for field_name, surrogate in heap_models.items():
        predicts[field_name] = surrogate.predictor(surrogate.held)
        rec = heap[field_name]
        targets[field_name] = (rec["mean"], rec["sd"] ** 2 / rec["n"])
    labels = {"angle_deg": ANGLE_COLUMN, **{f: rec["column"] for f, rec in heap.items()}}
    block = region.joint_region(predicts, targets, angle.box, labels=labels)
    block["measured"] = {
        "angle_deg": {
            "column": ANGLE_COLUMN,
            "unit": "deg",
            **{k: measured_angle[k] for k in ("sd_deg", "n", "sd_source")},
            "mean": measured_angle["angle_deg"],
        },
        **heap,
    }
    block["held"] = dict(angle.held)
    block["model_residual_sd"] = {
        "angle_deg": angle.residual_sd,
        **{f: s.residual_sd for f, s in heap_models.items()},
    }
    return block


def joint_rule(heap: dict) -> str:
    return RULE_JOINT.format(heap=", ".join(rec["column"] for rec in heap.values()))


# -- the sequential (Gaussian-process) route ----------------------------------------------


def _gp(X: np.ndarray, y: np.ndarray):
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    kernel = ConstantKernel(25.0, (1e-2, 1e4)) * Matern(
        length_scale=[0.5, 0.5], length_scale_bounds=(0.05, 20.0), nu=2.5
    ) + WhiteKernel(4.0, (1e-2, 50.0))
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=4, random_state=0)
    with warnings.catch_warnings():  # a noise level at its bound is a fit, not a failure
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gp.fit(X, y)


def _gp_noise(gp, y: np.ndarray) -> float:
    """The fitted pile-noise variance of ``gp`` (deg²): its white-noise level in the units
    of ``y`` (the fit normalises the response)."""
    return float(np.exp(gp.kernel_.k2.theta[0])) * float(np.std(y)) ** 2 if len(y) > 1 else 0.0


def _gp_latent(gp, unit: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and the latent sd (without the pile noise) of ``gp`` at unit-square points."""
    mean, sd = gp.predict(unit, return_std=True)
    return mean, np.sqrt(np.maximum(sd**2 - _gp_noise(gp, y), 0.0))


BATCH_SPACING = 0.15  # of the unit square, between the runs of one batch


def _spread_best(grid: np.ndarray, score: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` best-scoring grid points, each at least ``BATCH_SPACING`` from the others."""
    chosen: list[np.ndarray] = []
    for index in np.argsort(score)[::-1]:
        point = grid[index]
        if all(np.linalg.norm(point - c) >= BATCH_SPACING for c in chosen):
            chosen.append(point)
        if len(chosen) == k:
            break
    return np.array(chosen)


def sequential_stage(
    campaign: ReposeCampaign,
    ranges,
    base: dict[str, float],
    target: float,
    tolerance_deg: float = SEQUENTIAL_TOLERANCE_DEG,
    max_runs: int = SEQUENTIAL_MAX,
    batch_size: int = 1,
) -> dict:
    """GP-guided runs over (X5, X6) until the model's target point is stable.

    Each step fits the GP to every run so far and proposes the point on the target level
    (predicted angle = target) nearest the middle of the ranges; the next run goes where
    the straddle score 1.96·sd − |mean − target| is largest (the model least sure which side
    of the target it is). It stops when the proposal's predicted angle and its latent sd are
    both within ``tolerance_deg`` of the target over two consecutive fits, or at ``max_runs``.
    ``batch_size`` runs go out per step (one per worker): the best-scoring points at least
    ``BATCH_SPACING`` apart in the unit square.
    """
    names = list(CALIBRATED)
    lo = np.array([ranges[n][0] for n in names])
    hi = np.array([ranges[n][1] for n in names])

    def to_unit(p):
        return (np.asarray(p) - lo) / (hi - lo)

    def natural(u):
        return {**base, **{n: float(lo[k] + u[k] * (hi[k] - lo[k])) for k, n in enumerate(names)}}

    start = np.array([[0.125, 0.625], [0.375, 0.125], [0.625, 0.875], [0.875, 0.375]])
    X = start[:SEQUENTIAL_START]
    seeds = [SEQUENTIAL_SEED + k for k in range(len(X))]
    y = campaign.angles([natural(u) for u in X], seeds, "sequential")
    grid = np.array([[a, b] for a in np.linspace(0, 1, 41) for b in np.linspace(0, 1, 41)])
    history, stable = [], 0
    while True:
        gp = _gp(X, y)
        mean, latent = _gp_latent(gp, grid, y)
        on_level = np.abs(mean - target)
        near = on_level <= max(tolerance_deg, float(np.quantile(on_level, 0.02)))
        candidates = np.where(near)[0]
        best = candidates[np.argmin(np.sum((grid[candidates] - 0.5) ** 2, axis=1))]
        proposal = grid[best]
        history.append(
            {
                "runs": len(y),
                "proposal": natural(proposal),
                "predicted_deg": float(mean[best]),
                "latent_sd_deg": float(latent[best]),
            }
        )
        hit = abs(mean[best] - target) <= tolerance_deg and latent[best] <= tolerance_deg * 3
        stable = stable + 1 if hit else 0
        if stable >= 2 or len(y) >= max_runs:
            break
        score = 1.96 * latent - np.abs(mean - target)
        batch = _spread_best(grid, score, min(batch_size, max_runs - len(y)))
        new_seeds = [SEQUENTIAL_SEED + len(seeds) + k for k in range(len(batch))]
        X = np.vstack([X, batch])
        seeds.extend(new_seeds)
        y = np.append(y, campaign.angles([natural(u) for u in batch], new_seeds, "sequential"))
    level = [natural(grid[k]) for k in np.where(np.abs(mean - target) <= tolerance_deg)[0]]
    return {
        "point": natural(proposal),
        "runs": [
            {**natural(u), "seed": s, "angle_deg": float(a)}
            for u, s, a in zip(X, seeds, y, strict=True)
        ],
        "history": history,
        "stopped": "stable" if stable >= 2 else f"run limit {max_runs}",
        "kernel": str(gp.kernel_),
        "equivalent_pairs": [{n: p[n] for n in names} for p in level],
        "to_unit": to_unit,
        "gp": gp,
        "angles": y,
    }


# -- the calibration ----------------------------------------------------------------------


def calibrate_repose(
    dataset,
    preset: Preset,
    store: RunStore,
    out_dir: Path,
    results_dir: Path | None = None,
    route: str = "doe",
    confirm: int | None = None,
    workers: int = 1,
    report: Callable[[str], None] = lambda line: None,
    until: str = "confirm",
    precision_deg: float = DEFAULT_PRECISION_DEG,
    confirm_max: int | None = None,
) -> dict:
    """Calibrate inter-tuber static and rolling friction to the measured angle of repose.

    ``until`` stops the DoE route after a stage (``STAGES``); the earlier stages' runs come
    from the run store when they were run before. The confirmation takes ``confirm`` piles
    when given, else as many as give its mean to ``precision_deg`` at 95 % from the
    measured pile scatter (:func:`confirmation_size`), at most ``confirm_max`` (default:
    the preset's ``repose_confirm_max``). Writes ``result.json`` into ``out_dir`` and, once
    confirmed, the include file ``material-card.liggghts`` and the last pile's pictures.
    """
    started = time.perf_counter()
    if route not in ("doe", "sequential"):
        raise PotatodemError(f"unknown route '{route}' (choose doe or sequential)")
    if until not in STAGES:
        raise PotatodemError(f"unknown stage '{until}' (stages: {', '.join(STAGES)})")
    last = STAGES.index(until)
    engine.executable()
    target, target_sd, target_n = measured_angle(dataset)
    heap = measured_heap(dataset)
    ranges = factor_ranges(dataset)
    base, sources = base_values(dataset, results_dir)
    for line in uncalibrated_lines(sources, results_dir):
        report(line)
    held_value = float(dataset.get("tests.repose.held_tuber_steel_friction", base[HELD]))
    held = {HELD: held_value}
    base_held = {**base, **held}
    rig = ReposeRig.from_dataset(dataset, preset, base_held)
    campaign = ReposeCampaign(store, rig, workers, report)
    cap = int(confirm_max if confirm_max is not None else preset.repose_confirm_max)
    check_range("confirmation precision (deg)", precision_deg, 0.0, 90.0, open_low=True)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result: dict = {
        "test": "angle of repose (cylinder lifting)",
        "route": route,
        "target": {"angle_deg": target, "sd_deg": target_sd, "n": target_n, "heap": heap},
        "factors": {n: {"name": FACTORS[n][0], "range": list(ranges[n])} for n in FACTORS},
        "held": held,
        "base_values": {n: {"value": base[n], "source": sources[n]} for n in FACTORS},
        "rig": rig.geometry.describe(rig.mix),
        "scale": scale_check(preset.name),
        "mix_mass": mix_mass_check(dataset, rig.mix),
        "geometry": asdict(rig.geometry),
        "spheres_per_clump": preset.repose_clump_spheres,
        "preset": preset.name,
        "assumptions": [
            "tests.repose.factor_ranges: "
            + str(
                dataset.get("assumptions", {}).get(
                    "tests.repose.factor_ranges", "factor ranges not measured"
                )
            ),
            "the ascent follows a surface factor's physical sign (friction steepens a pile) "
            "where the screen's effect is not significant",
            "the angle is read from the simulated pile's height map (cells of "
            f"{repose_cell_mm():g} mm), flank between 20 % and 80 % of its height",
        ],
    }

    def finish(stage: str) -> dict:
        result["stopped_after"] = stage
        result["runs"] = _runs(campaign)
        result["provenance"] = run_provenance(campaign.outcomes, store)
        result["wall_time_s"] = time.perf_counter() - started
        write_json_atomic(out_dir / f"{stage}.json", result)
        return result

    if route == "doe":
        scr = screen_stage(campaign, ranges, base)
        pareto_plot(scr["screening"], out_dir / "pareto.png")
        result["screen"] = _screen_dict(scr)
        if last == 0:
            return finish("screen")
        asc = ascent_stage(campaign, scr["screening"], ranges, base_held, target)
        result["ascend"] = _ascent_dict(asc)
        if last == 1:
            return finish("ascend")
        levels = surface_levels(asc, ranges)
        srf = surface_stage(campaign, levels, base_held)
        model = srf["model"]
        _write_surface(model, srf["design"], out_dir)
        result["surface"] = _surface_dict(srf, levels)
        if last == 2:
            return finish("surface")
        opt = optimise_stage(srf, target, held)
        point = {**srf["fixed"], **opt["values"]}
        result["optimise"] = {
            "values": opt["values"],
            "predicted_deg": opt["predicted"],
            "free": opt["free"],
            "fixed": opt["fixed"],
            "reached": opt["reached"],
            "note": opt["note"],
            "equivalent_pairs": None
            if opt["solution_curve"] is None
            else opt["solution_curve"].to_dict(orient="records"),
        }
        if heap:  # the angle and the heap together pick the pair to confirm
            angle_model = surface_surrogate(model, {**held, **srf["fixed"]})
            measured, _ = measured_angle_sd(
                result["target"], pile_scatter(campaign.log), angle_model.residual_sd
            )
            models = heap_surrogates(
                campaign.log, levels, srf["fixed"], {**held, **srf["fixed"]}, heap
            )
            chosen = joint_block(angle_model, models, heap, measured)
            point.update({n: chosen["best"][n] for n in CALIBRATED})
            opt["values"].update({n: chosen["best"][n] for n in CALIBRATED})
            result["joint_choice"] = {
                "values": {n: chosen["best"][n] for n in CALIBRATED},
                "rule": joint_rule(heap),
                "from_piles": "the Box–Behnken piles and the ascent steps inside its box",
            }
        if last == 3:
            surrogate = surface_surrogate(model, {**held, **srf["fixed"]})
            result["region"] = region_block(surrogate, opt["values"], result, campaign.log)
            return finish("optimize")
    else:
        seq = sequential_stage(campaign, ranges, base_held, target, batch_size=max(1, workers))
        point = seq["point"]
        if heap:
            angle_model = gp_surrogate(seq["gp"], seq["angles"], ranges)
            measured, _ = measured_angle_sd(
                result["target"], pile_scatter(campaign.log), angle_model.residual_sd
            )
            models = gp_heap_surrogates(campaign.log, ranges, heap)
            chosen = joint_block(angle_model, models, heap, measured)
            point = {**point, **{n: chosen["best"][n] for n in CALIBRATED}}
            result["joint_choice"] = {
                "values": {n: chosen["best"][n] for n in CALIBRATED},
                "rule": joint_rule(heap),
                "from_piles": "the sequential runs",
            }
        model = None
        result["sequential"] = {k: v for k, v in seq.items() if k not in SEQUENTIAL_OBJECTS}
    conf = confirm_stage(campaign, point, target, confirm, precision_deg, cap)
    result["confirm"] = conf
    if model is not None:  # the surface refitted to every pile inside its box
        model, result["surface_all_piles"] = all_piles_surface(campaign.log, levels, srf["fixed"])
        half = abs(conf["interval_deg"][1] - conf["mean_deg"])
        intervals = factor_intervals(model, point, CALIBRATED, half)
    else:
        intervals = _sequential_intervals(result["sequential"]["equivalent_pairs"])
    result["calibrated"] = {
        n: {
            "name": FACTORS[n][0],
            "value": float(point[n]),
            "interval": intervals.get(n),
            "study": STUDY_VALUES[n],
        }
        for n in CALIBRATED
    }
    result["calibrated"]["interval_rule"] = (
        "the values whose predicted angle lies within the confirmation mean's 95 % half-width "
        "of the prediction at the optimum, the other factor held"
        if model is not None
        else "the range of each factor along the model's target level (the equivalent pairs)"
    )
    result["calibrated"]["rule"] = card_rule(result)
    if model is not None:
        surrogate = surface_surrogate(model, {**held, **srf["fixed"]})
    else:
        surrogate = gp_surrogate(seq["gp"], seq["angles"], ranges)
    result["region"] = region_block(surrogate, point, result, campaign.log)
    if heap:
        if model is not None:
            models = heap_surrogates(
                campaign.log, levels, srf["fixed"], {**held, **srf["fixed"]}, heap
            )
        else:
            models = gp_heap_surrogates(campaign.log, ranges, heap)
        joint = joint_block(surrogate, models, heap, result["region"]["measured"])
        result["joint"] = joint
        for n in CALIBRATED:
            result["calibrated"][n]["interval"] = joint["intervals"][n]["interval"]
            result["calibrated"][n]["determined"] = joint["intervals"][n]["determined"]
        result["calibrated"]["interval_rule"] = (
            "each factor's 95 % profile interval given the recorded angle and "
            + ", ".join(rec["column"] for rec in heap.values())
            + " together (chi² within 3.84 of its least, the other factor free)"
        )
        result["region"]["words"] += joint["words"]
    model_runs = [r for r in campaign.log if r["stage"] in ("surface", "sequential")]
    region_plot(result["region"], out_dir / "region.png", model_runs, joint=result.get("joint"))
    result["identified"] = _identified(result)
    result["equivalence"] = (
        "the angle of repose alone does not separate static from rolling friction: every pair "
        "on the target level (equivalent_pairs) gives the same angle"
        + (
            "; the recorded "
            + ", ".join(rec["column"] for rec in heap.values())
            + " are weighed with it (joint)"
            if heap
            else "; a second bulk observable is needed to pick one: record the collapse time "
            "(collapse_time_s, from the pile camera's frames) beside the angle"
        )
    )
    result["runs"] = _runs(campaign)
    result["provenance"] = run_provenance(campaign.outcomes, store)
    result["provenance"]["tool"] = f"potatodem {__version__}"
    result["wall_time_s"] = time.perf_counter() - started
    final = factor_card(rig.base, {n: point[n] for n in point if n in FACTORS})
    write_json_atomic(out_dir / RESULT, result)
    how = f"angle of repose, {route} route, {preset.name} preset"
    calibrated = [(FACTORS[n][0], float(point[n]), how) for n in CALIBRATED]
    text = material_card_text(final, _card_title(result), calibrated)
    write_text_atomic(out_dir / CARD, text)
    from potatodem.workflows.repose_run import plot_profiles, render_pile

    if campaign.outcomes:
        pile = campaign.outcomes[-1].result["observables"]  # the last confirmation pile
        plot_profiles(pile, out_dir / "confirmation-profile.png")
        render_pile(pile, out_dir / "confirmation-pile.png")
    result["pictures"] = sorted(p.name for p in out_dir.glob("*.png"))
    write_json_atomic(out_dir / RESULT, result)
    pd.DataFrame(campaign.log).to_csv(out_dir / "runs.csv", index=False)
    return result


def repose_cell_mm() -> float:
    from potatodem.experiments.repose_angle import CELL_M

    return CELL_M * 1000


def _identified(result: dict) -> dict:
    """Whether the runs pin the calibrated pair down: the surface model's F test, the
    confirmation's interval, and the spread of the equivalent pairs, in words."""
    notes, ok = [], True
    surface = result.get("surface")
    if surface:
        model = next(r for r in surface["anova"] if r["index"] == "Model")
        if not model["p"] < 0.05:
            ok = False
            notes.append(
                f"the fitted surface is not significant (model p = {model['p']:.3g}): over its "
                "box the angle hardly changes with X2, X5 and X6 against the pile-to-pile "
                f"scatter (pure-error sd {_pure_error_sd(surface):.2f}°)"
            )
    refit = result.get("surface_all_piles")
    if refit and refit.get("lack_of_fit", {}).get("p", 1.0) < 0.05:
        ok = False
        notes.append(refit["words"][0])
    conf = result["confirm"]
    size = conf.get("size", {})
    if size.get("reached") is False:
        notes.append(
            f"the confirmation mean is known to ±{size['reached_deg']:.2f}° (95 %), not the "
            f"stated ±{size['precision_deg']:g}°"
            + (f": the {size['cap']}-pile cap stopped it" if size.get("capped") else "")
        )
    if conf.get("target_inside_interval") is False:
        ok = False
        notes.append("the confirmation piles' 95 % interval excludes the target")
    elif not conf["within_study_error"]:
        notes.append(
            f"the confirmation mean misses the target by {conf['relative_error_percent']:.1f} %, "
            "within the piles' own 95 % interval"
        )
    for name in CALIBRATED:
        interval = result["calibrated"][name]["interval"]
        low, high = result["factors"][name]["range"]
        if interval and interval[1] - interval[0] > 0.4 * (high - low):
            ok = False
            notes.append(
                f"{name} is loosely determined: [{interval[0]:.3g}, {interval[1]:.3g}] spans "
                f"{(interval[1] - interval[0]) / (high - low):.0%} of its range"
            )
    return {"identified": ok, "notes": notes}


def _pure_error_sd(surface: dict) -> float:
    row = next((r for r in surface["anova"] if r["index"] == "Pure Error"), None)
    return float(np.sqrt(row["mean_square"])) if row else float("nan")


def _runs(campaign: ReposeCampaign) -> dict:
    stages = pd.Series([r["stage"] for r in campaign.log], dtype=object)
    return {
        "total": len(campaign.log),
        "by_stage": {k: int(v) for k, v in stages.value_counts().items()},
        "log": campaign.log,
    }


def _card_title(result) -> str:
    c = result["calibrated"]
    return (
        f"inter-tuber friction from the angle of repose ({result['route']} route): "
        f"static {c['X5']['value']:.4f}, rolling {c['X6']['value']:.4f}"
    )


def _sequential_intervals(pairs) -> dict:
    if not pairs:
        return {}
    frame = pd.DataFrame(pairs)
    return {n: [float(frame[n].min()), float(frame[n].max())] for n in frame}


def _screen_dict(scr) -> dict:
    s = scr["screening"]
    return {
        "design": scr["design"].reset_index().to_dict(orient="records"),
        "effects": s.effects.reset_index().to_dict(orient="records"),
        "significant": s.significant,
        "model": s.model,
        "r2": s.r2,
        "adj_r2": s.adj_r2,
        "cv_percent": s.cv_percent,
        "mean": s.mean,
        "std_dev": s.std_dev,
    }


def _ascent_dict(asc) -> dict:
    return {
        "factors": asc["factors"],
        "largest_effects": asc["largest_effects"],
        "screen_agrees": asc["screen_agrees"],
        "direction_from": asc["direction_from"],
        "significant": asc["significant"],
        "path": asc["path"].reset_index().to_dict(orient="records"),
        "centre_step": asc["centre_step"],
        "note": asc["note"],
    }


def _surface_dict(srf, levels) -> dict:
    m = srf["model"]
    return {
        "levels": {n: list(v) for n, v in levels.items()},
        "fixed": srf["fixed"],
        "design": srf["design"].reset_index().to_dict(orient="records"),
        "anova": m.anova_.reset_index().to_dict(orient="records"),
        "fit": {
            "std_dev": m.std_dev_,
            "mean": m.mean_,
            "cv_percent": m.cv_percent_,
            "r2": m.r2_,
            "adj_r2": m.adj_r2_,
            "pred_r2": m.pred_r2_,
            "press": m.press_,
            "adeq_precision": m.adeq_precision_,
        },
        "coded_equation": m.equation("AoR"),
        "actual_coefficients": m.actual_coefficients(),
    }


def _write_surface(model, design: pd.DataFrame, out_dir: Path) -> None:
    try:
        from potatodem.fitting import rsm_report
    except ImportError:  # pragma: no cover - the report module ships with the package
        rsm_report = None
    if rsm_report is not None and hasattr(rsm_report, "write_rsm_outputs"):
        rsm_report.write_rsm_outputs(model, design, out_dir, "angle_deg")
    write_text_atomic(out_dir / "surface_design.csv", design.to_csv())


def summary(result: dict) -> str:
    c, conf = result["calibrated"], result["confirm"]
    lines = [
        f"angle of repose, {result['route']} route ({result['preset']} preset; {result['rig']})",
        f"  target {result['target']['angle_deg']:.2f}° (measured, n = {result['target']['n']})",
    ]
    for n in CALIBRATED:
        iv = c[n]["interval"]
        span = f" [{iv[0]:.4f}, {iv[1]:.4f}]" if iv else ""
        lines.append(f"  {c[n]['name']}: {c[n]['value']:.4f}{span} (study {c[n]['study']:g})")
    lines.append(
        f"  confirmation: {conf['mean_deg']:.2f}° ± {conf['sd_deg']:.2f}° over "
        f"{len(conf['angles_deg'])} piles, 95 % interval [{conf['interval_deg'][0]:.2f}, "
        f"{conf['interval_deg'][1]:.2f}]°, error {conf['relative_error_percent']:.2f} % "
        f"(study {STUDY_VALUES['error_percent']} %)"
    )
    size = conf.get("size")
    if size:
        lines.append("  " + confirmation_words(size))
    refit = result.get("surface_all_piles")
    if refit:
        lines.append(
            f"  surface refitted to all {refit['piles']} piles in its box "
            f"({refit['by_stage']}): " + "; ".join(refit["words"])
        )
    lines.append(f"  DEM runs: {result['runs']['total']} ({result['runs']['by_stage']})")
    if result.get("scale"):
        lines.append("  the rig's scale: " + result["scale"]["words"])
    for note in result.get("identified", {}).get("notes", []):
        lines.append("  note: " + note)
    lines.append("  " + result["equivalence"])
    if "region" in result:
        lines.extend(region_summary(result["region"]))
    else:
        lines.append("  the card's pair: " + result["calibrated"]["rule"])
    return "\n".join(lines)


def confirmation_words(size: dict) -> str:
    """The confirmation's size and the precision it reached, in one sentence."""
    reached = (
        f"reached ±{size['reached_deg']:.2f}° at {size['confidence'] * 100:g} %, "
        f"{'within' if size['reached'] else 'short of'} the stated ±{size['precision_deg']:g}°"
    )
    if "needed" not in size:
        return f"confirmation: {size['rule']}; {reached}"
    return (
        f"confirmation size: {size['n']} piles ({size['needed']} needed for "
        f"±{size['precision_deg']:g}° with s {size['sd_deg']:.2f}° over {size['df']} df"
        + (f", capped at {size['cap']}" if size["capped"] else "")
        + f"); {reached}"
    )


def region_summary(block: dict) -> list[str]:
    """The region's lines of the summary: extent, curve, band, profile, words."""
    m = block["measured"]
    held = "".join(f"{n} held at {v:g}; " for n, v in block["held"].items())
    lines = [
        f"  region of (X5, X6) at {block['z']:g}·σ ({held}measured {m['angle_deg']:g}°, "
        f"sd {m['sd_deg']:.2f}° ({m['sd_source']}), n {m['n']}; pile-to-pile sd "
        f"{block['pile_scatter']['sd_deg']:.2f}° over {block['pile_scatter']['df']} df):"
    ]
    lines.extend("    " + w for w in block["words"])
    profile = block.get("profile")
    if profile and profile["extent"]:
        e = profile["extent"]
        lines.append(
            f"    with {', '.join(profile['free'])} free over the box: "
            f"{profile['fraction_of_box']:.0%} of it, X5 {e['X5'][0]:.3g} to {e['X5'][1]:.3g}, "
            f"X6 {e['X6'][0]:.3g} to {e['X6'][1]:.3g}"
        )
    for note in block["assumptions"]:
        lines.append("    assumed: " + note)
    return lines


def stage_summary(result: dict, stage: str) -> str:
    """A few lines on one DoE stage."""
    lines = [f"angle of repose, DoE {stage} ({result['preset']} preset; {result['rig']})"]
    if stage == "screen":
        s = result["screen"]
        lines.append(f"  R² {s['r2']:.3f}, adj R² {s['adj_r2']:.3f}, CV {s['cv_percent']:.2f} %")
        for row in s["effects"]:
            mark = "**" if row["significant_01"] else ("*" if row["significant_05"] else "")
            lines.append(
                f"  {row['index'] if 'index' in row else row.get('factor', '?')}: effect "
                f"{row['effect']:+.2f}°, p {row['p']:.3g} {mark}"
            )
    elif stage == "ascend":
        a = result["ascend"]
        for row in a["path"]:
            values = ", ".join(f"{n} {row[n]:.3f}" for n in a["factors"])
            lines.append(f"  step {row['step']}: {values}: {row['angle_deg']:.2f}°")
        lines.append(f"  {a['note']}; the surface is centred on step {a['centre_step']}")
    elif stage == "surface":
        f = result["surface"]["fit"]
        lines.append(
            f"  R² {f['r2']:.3f}, adj R² {f['adj_r2']:.3f}, pred R² {f['pred_r2']:.3f}, "
            f"CV {f['cv_percent']:.2f} %, adeq precision {f['adeq_precision']:.2f}"
        )
        lines.append("  " + result["surface"]["coded_equation"])
    elif stage == "optimize":
        o = result["optimise"]
        values = ", ".join(f"{n} {v:.4f}" for n, v in o["values"].items())
        lines.append(f"  {values}: predicted {o['predicted_deg']:.2f}° ({o['note']})")
        if "region" in result:
            lines.extend(region_summary(result["region"]))
    return "\n".join(lines)
