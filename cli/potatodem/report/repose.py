"""Part 3 of the report: the inter-tuber friction from the angle of repose (DoE route:
screening, steepest ascent, response surface, optimisation, confirmation; sequential route),
the likelihood region of (X5, X6) and the calibrated values."""

from __future__ import annotations

import math

from potatodem.report.common import (
    Context,
    Loaded,
    Section,
    as_dict,
    as_list,
    as_text,
    dig,
    fixed,
    guarded,
    interval,
    is_number,
    num,
    pm,
    stage_images,
)

REPOSE_IMAGES = [
    ("pareto.png", "Pareto chart of the screening effects"),
    ("region.png", "The likelihood region of (X5, X6), the equivalence curve and its band"),
    ("contour_*.png", "Contour of the predicted angle over {pair}, the others at their centre"),
    ("surface_*.png", "Response surface of the angle over {pair}, the others at their centre"),
    ("confirmation-pile.png", "The last confirmation pile"),
    ("confirmation-profile.png", "Profiles of the last confirmation pile"),
]


@guarded
def repose_section(ctx: Context, sec: Section, loaded: Loaded) -> None:
    data = loaded.data
    target = as_dict(data.get("target"))
    sec.facts(
        [
            ("test", as_text(data.get("test"))),
            ("route", as_text(data.get("route"))),
            ("measured angle (°)", pm(target.get("angle_deg"), target.get("sd_deg"))),
            ("replicates n", num(target.get("n"))),
            ("rig", as_text(data.get("rig"))),
            ("spheres per clump", num(data.get("spheres_per_clump"))),
            ("stopped after", as_text(data.get("stopped_after"))),
        ],
        "Measured and simulated rig",
    )
    factors = as_dict(data.get("factors"))
    base = as_dict(data.get("base_values"))
    held = as_dict(data.get("held"))
    sec.table(
        ["factor", "name", "range", "base value", "source"],
        [
            [
                name,
                str(as_dict(f).get("name", "—")),
                interval(as_dict(f).get("range"), 3),
                num(held[name]) + " (held)" if name in held else num(dig(base, name, "value")),
                str(dig(base, name, "source", default="—")),
            ]
            for name, f in factors.items()
        ],
        "Factors",
    )
    _repose_screen(sec, as_dict(data.get("screen")))
    _repose_ascend(sec, as_dict(data.get("ascend")))
    _repose_surface(sec, as_dict(data.get("surface")))
    _repose_sequential(sec, as_dict(data.get("sequential")))
    opt = as_dict(data.get("optimise"))
    if opt:
        sec.facts(
            [
                (
                    "values",
                    ", ".join(f"{k} {fixed(v)}" for k, v in as_dict(opt.get("values")).items())
                    or None,
                ),
                ("predicted angle (°)", num(opt.get("predicted_deg"))),
                ("reached the target", num(opt.get("reached"))),
                ("free", ", ".join(map(str, as_list(opt.get("free")))) or None),
                (
                    "fixed",
                    ", ".join(f"{k} {num(v)}" for k, v in as_dict(opt.get("fixed")).items())
                    or None,
                ),
                (
                    "equivalent pairs",
                    num(len(as_list(opt.get("equivalent_pairs"))))
                    if as_list(opt.get("equivalent_pairs"))
                    else None,
                ),
            ],
            "Optimisation",
        )
        sec.text(opt.get("note"))
        pairs = [p for p in as_list(opt.get("equivalent_pairs")) if isinstance(p, dict)]
        _pairs_table(sec, pairs, "Equivalent pairs on the target level (the same predicted angle)")
    conf = as_dict(data.get("confirm"))
    if conf:
        sec.facts(
            [
                (
                    "point",
                    ", ".join(f"{k} {num(v)}" for k, v in as_dict(conf.get("point")).items())
                    or None,
                ),
                ("angles (°)", num(conf.get("angles_deg"))),
                ("mean ± sd (°)", pm(conf.get("mean_deg"), conf.get("sd_deg"))),
                ("95 % interval (°)", interval(conf.get("interval_deg"), 2)),
                ("error (°)", num(conf.get("error_deg"))),
                (
                    "relative error",
                    f"{num(conf.get('relative_error_percent'))} %"
                    if "relative_error_percent" in conf
                    else None,
                ),
                ("target inside the interval", num(conf.get("target_inside_interval"))),
                ("within the study's error", num(conf.get("within_study_error"))),
                *_confirmation_size_facts(as_dict(conf.get("size"))),
            ],
            "Confirmation piles",
        )
        sec.text(as_dict(conf.get("size")).get("rule"), "How many confirmation piles")
    _repose_all_piles(sec, as_dict(data.get("surface_all_piles")))
    cal = as_dict(data.get("calibrated"))
    rows, heads = [], []
    for name, c in cal.items():
        if isinstance(c, dict):
            rows.append(
                [
                    name,
                    str(c.get("name", "—")),
                    fixed(c.get("value")),
                    interval(c.get("interval")),
                    num(c.get("study")),
                ]
            )
            heads.append(f"{name} = {fixed(c.get('value'))}")
            if is_number(c.get("value")):
                sec.values.append((str(c.get("name", name)), c["value"]))
    sec.table(
        ["factor", "name", "calibrated", "interval", "study"],
        rows,
        "Calibrated",
        note=as_text(cal.get("interval_rule")),
    )
    sec.text(data.get("equivalence"), "Equivalence")
    sec.text(cal.get("rule"), "The rule that picked the card's pair")
    _repose_region(sec, as_dict(data.get("region")))
    _repose_joint(sec, as_dict(data.get("joint")))
    sec.text(as_dict(data.get("scale")).get("words"), "The rig's scale against the study's")
    runs = as_dict(data.get("runs"))
    if runs:
        by_stage = ", ".join(f"{k} {v}" for k, v in as_dict(runs.get("by_stage")).items())
        sec.facts(
            [("DEM runs", f"{num(runs.get('total'))}" + (f" ({by_stage})" if by_stage else ""))]
        )
    extra = [a for a in as_list(data.get("assumptions")) if isinstance(a, str)]
    if extra:
        sec.details(f"Assumptions used ({len(extra)})", "\n".join(extra))
    sec.images(stage_images(loaded.folder, REPOSE_IMAGES))
    if rows:
        study = ", ".join(f"{r[0]} {r[4]}" for r in rows)
        sec.headline = "; ".join(heads) + f" (study {study})"
    elif loaded.status == "partial":
        sec.headline = f"partial: stopped after {loaded.partial_stage}"
    else:
        sec.headline = "no calibrated value"


def _repose_region(sec: Section, block: dict) -> None:
    """The likelihood region of (X5, X6): its extent, the determined combination, the
    curve's ends, the measured angle's sd with its source, and the region's words."""
    if not block:
        return
    det = as_dict(block.get("determined"))
    measured = as_dict(block.get("measured"))
    combo = as_dict(det.get("combination"))
    extent, curve = as_dict(block.get("extent")), as_dict(block.get("curve_extent"))
    sec.facts(
        [
            ("rule", as_text(block.get("rule"))),
            (
                "measured sd (°)",
                f"{num(measured.get('sd_deg'))} ({as_text(measured.get('sd_source'))})"
                if measured
                else None,
            ),
            ("pile-to-pile sd (°)", num(dig(block, "pile_scatter", "sd_deg"))),
            ("region X5", interval(extent.get("X5"))),
            ("region X6", interval(extent.get("X6"))),
            ("fraction of the box", num(block.get("fraction_of_box"))),
            (
                "determined combination",
                " + ".join(f"{fixed(v)}·{k}" for k, v in combo.items())
                + f" = {fixed(det.get('value'))} ± {fixed(det.get('half_width'))}"
                if combo
                else None,
            ),
            ("curve X5", interval(curve.get("X5"))),
            ("curve X6", interval(curve.get("X6"))),
        ],
        "Likelihood region of (X5, X6)",
    )
    sec.text("\n".join(w for w in as_list(block.get("words")) if isinstance(w, str)), "In words")


def _repose_joint(sec: Section, block: dict) -> None:
    """The angle with the heap's recorded measures: what each measured, each factor's
    interval with the share of its box, the best pair and whether it fits them all."""
    if not block:
        return
    rows = []
    for name, rec in as_dict(block.get("measured")).items():
        rec = as_dict(rec)
        rows.append(
            [
                as_text(rec.get("column")) or name,
                f"{num(rec.get('mean'))} {as_text(rec.get('unit'))}",
                num(rec.get("sd", rec.get("sd_deg"))),
                num(rec.get("n")),
                num(dig(block, "best", "z", name)),
            ]
        )
    sec.table(
        ["recorded", "mean", "sd", "n", "z at the best pair"],
        rows,
        "The angle with the heap's measures",
        note=as_text(block.get("rule")),
    )
    facts = []
    for name, iv in as_dict(block.get("intervals")).items():
        iv = as_dict(iv)
        share = iv.get("fraction_of_range")
        facts.append(
            (
                f"{name} (95 %)",
                interval(iv.get("interval"))
                + (f", {share:.0%} of its box" if is_number(share) else "")
                + ("" if iv.get("determined", True) else ": not determined"),
            )
        )
    best = as_dict(block.get("best"))
    facts.append(("best pair", f"X5 {fixed(best.get('X5'))}, X6 {fixed(best.get('X6'))}"))
    facts.append(("every measure reproduced", "yes" if block.get("consistent") else "no"))
    sec.facts(facts, "Determined together")
    sec.text("\n".join(w for w in as_list(block.get("words")) if isinstance(w, str)), "In words")


def _pairs_table(sec: Section, pairs: list[dict], title: str, most: int = 25) -> None:
    """Factor pairs along the model's target level, thinned to about ``most`` rows."""
    if not pairs:
        return
    step = max(1, math.ceil(len(pairs) / most))
    shown = pairs[::step]
    names = [n for n in ("X5", "X6") if any(n in p for p in shown)] or sorted(shown[0])
    note = f"{len(shown)} of the {len(pairs)} pairs, evenly spaced" if step > 1 else None
    sec.table(names, [[fixed(p.get(n)) for n in names] for p in shown], title, note=note)


def _sig(row: dict) -> str:
    if row.get("significant_01") is True:
        return "**"
    if row.get("significant_05") is True:
        return "*"
    p = row.get("p")
    if is_number(p) and math.isfinite(p):
        return "**" if p < 0.01 else ("*" if p < 0.05 else "")
    return ""


def _repose_screen(sec: Section, screen: dict) -> None:
    if not screen:
        return
    rows = [
        [
            str(e.get("index") or e.get("factor") or "?"),
            num(e.get("effect")),
            num(e.get("coefficient")),
            num(e.get("sum_of_squares")),
            num(e.get("contribution_percent"), 3),
            num(e.get("t")),
            num(e.get("F")),
            num(e.get("p"), 3),
            _sig(e),
        ]
        for e in as_list(screen.get("effects"))
        if isinstance(e, dict)
    ]
    model = as_dict(screen.get("model"))
    if model:
        rows.insert(
            0,
            [
                "Model",
                "—",
                "—",
                num(model.get("sum_of_squares")),
                "—",
                "—",
                num(model.get("F")),
                num(model.get("p"), 3),
                _sig(model),
            ],
        )
    sec.table(
        [
            "source",
            "effect (°)",
            "coefficient",
            "sum of squares",
            "contribution %",
            "t",
            "F",
            "p",
            "",
        ],
        rows,
        "Screening (Plackett–Burman): effects on the angle",
        note="* p < 0.05, ** p < 0.01",
    )
    sec.facts(
        [
            ("R²", fixed(screen.get("r2"), 4)),
            ("adjusted R²", fixed(screen.get("adj_r2"), 4)),
            ("C.V. %", num(screen.get("cv_percent"))),
            ("mean (°)", num(screen.get("mean"))),
            ("std. dev. (°)", num(screen.get("std_dev"))),
            (
                "significant",
                ", ".join(map(str, as_list(screen.get("significant")))) or "none"
                if "significant" in screen
                else None,
            ),
            (
                "design runs",
                num(len(as_list(screen.get("design")))) if "design" in screen else None,
            ),
        ],
        "Screening fit",
    )


def _repose_ascend(sec: Section, ascend: dict) -> None:
    if not ascend:
        return
    factors = [str(f) for f in as_list(ascend.get("factors"))]
    path = [p for p in as_list(ascend.get("path")) if isinstance(p, dict)]
    sec.table(
        ["step", *factors, "angle (°)"],
        [
            [num(p.get("step")), *(num(p.get(f)) for f in factors), num(p.get("angle_deg"))]
            for p in path
        ],
        "Steepest ascent path",
    )
    sec.facts(
        [
            ("surface centred on step", num(ascend.get("centre_step"))),
            ("significant", ", ".join(map(str, as_list(ascend.get("significant")))) or None),
            (
                "largest effects",
                ", ".join(map(str, as_list(ascend.get("largest_effects")))) or None,
            ),
            ("screen agrees", num(ascend.get("screen_agrees"))),
        ]
    )
    sec.text(ascend.get("note"))


def _confirmation_size_facts(size: dict) -> list[tuple[str, str | None]]:
    """The confirmation's stated precision, the scatter it was sized from and the precision
    the piles reached."""
    if not size:
        return []
    sd = size.get("sd_deg")
    sized_from = f"{num(sd)} over {num(size.get('df'))} df" if sd is not None else None
    return [
        ("stated precision (°, 95 %)", num(size.get("precision_deg"))),
        ("pile sd it was sized from (°)", sized_from),
        ("piles needed", num(size.get("needed"))),
        ("cap", num(size.get("cap"))),
        ("precision reached (°, 95 %)", num(size.get("reached_deg"))),
        ("within the stated precision", num(size.get("reached"))),
    ]


def _repose_all_piles(sec: Section, refit: dict) -> None:
    """The quadratic refitted to every pile in the surface's box: its piles, lack of fit
    against the replicates' pure error, and what that says."""
    if not refit:
        return
    lof, pe = as_dict(refit.get("lack_of_fit")), as_dict(refit.get("pure_error"))
    fit = as_dict(refit.get("fit"))
    sec.facts(
        [
            ("piles", num(refit.get("piles"))),
            (
                "by stage",
                ", ".join(f"{k} {v}" for k, v in as_dict(refit.get("by_stage")).items()) or None,
            ),
            ("model p", num(refit.get("model_p"), 3)),
            ("lack of fit F, p", f"{num(lof.get('F'))}, {num(lof.get('p'), 3)}" if lof else None),
            (
                "pure-error sd (°)",
                f"{num(pe.get('sd_deg'))} over {num(pe.get('df'))} df" if pe else None,
            ),
            (
                "R², pred R²",
                f"{fixed(fit.get('r2'), 4)}, {fixed(fit.get('pred_r2'), 4)}" if fit else None,
            ),
        ],
        "The surface refitted to every pile in its box (each pile a replicate observation)",
    )
    sec.text(" ".join(str(w) for w in as_list(refit.get("words"))) or None)


def _repose_surface(sec: Section, surface: dict) -> None:
    if not surface:
        return
    levels = as_dict(surface.get("levels"))
    fixed_values = as_dict(surface.get("fixed"))
    sec.facts(
        [
            (
                "levels (low, centre, high)",
                "; ".join(f"{k} {num(v)}" for k, v in levels.items()) or None,
            ),
            ("held", ", ".join(f"{k} {num(v)}" for k, v in fixed_values.items()) or None),
            (
                "design runs",
                num(len(as_list(surface.get("design")))) if "design" in surface else None,
            ),
        ],
        "Response surface (Box–Behnken)",
    )
    sec.table(
        ["source", "sum of squares", "df", "mean square", "F", "p", ""],
        [
            [
                str(a.get("index") or a.get("source") or "?"),
                num(a.get("sum_of_squares")),
                num(a.get("df")),
                num(a.get("mean_square")),
                num(a.get("F")),
                num(a.get("p"), 3),
                _sig(a),
            ]
            for a in as_list(surface.get("anova"))
            if isinstance(a, dict)
        ],
        "ANOVA of the response surface",
        note="* p < 0.05, ** p < 0.01",
    )
    fit = as_dict(surface.get("fit"))
    sec.facts(
        [
            ("R²", fixed(fit.get("r2"), 4)),
            ("adjusted R²", fixed(fit.get("adj_r2"), 4)),
            ("predicted R²", fixed(fit.get("pred_r2"), 4)),
            ("adeq precision", num(fit.get("adeq_precision"))),
            ("C.V. %", num(fit.get("cv_percent"))),
            ("std. dev. (°)", num(fit.get("std_dev"))),
            ("mean (°)", num(fit.get("mean"))),
            ("PRESS", num(fit.get("press"))),
        ],
        "Surface fit",
    )
    sec.text(surface.get("coded_equation"), "Coded equation")
    coefficients = as_dict(surface.get("actual_coefficients"))
    sec.table(
        ["term", "coefficient (actual units)"],
        [[str(k), num(v, 5)] for k, v in coefficients.items()],
        "Equation in actual units",
    )


def _repose_sequential(sec: Section, seq: dict) -> None:
    if not seq:
        return
    history = [h for h in as_list(seq.get("history")) if isinstance(h, dict)]
    sec.table(
        ["runs", "proposal", "predicted (°)", "latent sd (°)"],
        [
            [
                num(h.get("runs")),
                ", ".join(
                    f"{k} {num(v)}"
                    for k, v in as_dict(h.get("proposal")).items()
                    if k in ("X5", "X6")
                ),
                num(h.get("predicted_deg")),
                num(h.get("latent_sd_deg")),
            ]
            for h in history
        ],
        "Sequential (Gaussian-process) route",
    )
    sec.facts(
        [
            ("stopped", as_text(seq.get("stopped"))),
            ("kernel", as_text(seq.get("kernel"))),
            ("runs", num(len(as_list(seq.get("runs")))) if "runs" in seq else None),
        ]
    )
    pairs = [p for p in as_list(seq.get("equivalent_pairs")) if isinstance(p, dict)]
    _pairs_table(sec, pairs, "Equivalent pairs on the target level (the same predicted angle)")
