"""A fitted response surface as Design-Expert reports it: the ANOVA table and fit statistics as
text, the coded and actual equations, ``anova.csv`` and ``analysis.json``, and contour and 3D
surface plots of the response over each pair of factors with the others at their centre.

Shared by ``potatodem doe analyze`` (a user's table) and the simulation-driven DoE commands.
The numbers are the model's own (:class:`~potatodem.fitting.doe.QuadraticRSM`); nothing here
fits anything.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from potatodem.fitting.doe import TERM_LETTERS, QuadraticRSM

SIGNIFICANT = 0.05
HIGHLY_SIGNIFICANT = 0.01
GRID_POINTS = 41
FIT_STATISTICS = (  # (key in analysis.json, attribute of the model, Design-Expert's label)
    ("std_dev", "std_dev_", "Std. Dev."),
    ("mean", "mean_", "Mean"),
    ("cv_percent", "cv_percent_", "C.V. %"),
    ("press", "press_", "PRESS"),
    ("r2", "r2_", "R²"),
    ("adj_r2", "adj_r2_", "Adjusted R²"),
    ("pred_r2", "pred_r2_", "Predicted R²"),
    ("adeq_precision", "adeq_precision_", "Adeq Precision"),
)


# -- names and numbers ------------------------------------------------------------------------


def model_kind(model: QuadraticRSM) -> str:
    """``linear``, ``2FI``, ``quadratic`` or ``reduced quadratic``, from the fitted terms."""
    n = len(model.factor_names_)
    if all(len(name) == 1 for name in model.terms_):
        return "linear"
    if not any(name.endswith("²") for name in model.terms_):
        return "2FI"
    return "quadratic" if len(model.terms_) == 2 * n + n * (n - 1) // 2 else "reduced quadratic"


def factor_letters(model: QuadraticRSM) -> dict[str, str]:
    """Design-Expert's letter per factor: ``{"A": "time_min", …}``."""
    return dict(zip(TERM_LETTERS, model.factor_names_, strict=False))


def factor_levels(model: QuadraticRSM) -> dict[str, tuple[float, float, float]]:
    """(low, centre, high) per factor in natural units; −1, 0, +1 for a model fitted coded."""
    if model.factors:
        return {name: tuple(map(float, model.factors[name])) for name in model.factor_names_}
    return {name: (-1.0, 0.0, 1.0) for name in model.factor_names_}


def _source_labels(model: QuadraticRSM) -> dict[str, str]:
    letters = factor_letters(model)
    return {term: f"{term}-{letters[term]}" if term in letters else term for term in model.terms_}


def _num(value: float, digits: int = 4) -> str:
    """``digits`` significant figures, in fixed point from 1e-4 to 1e7."""
    if value is None or math.isnan(value):
        return ""
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    if -4 <= magnitude < 7:
        return f"{value:.{max(0, digits - 1 - magnitude)}f}"
    return f"{value:.{digits - 1}e}"


def _p_value(p: float) -> str:
    if p is None or math.isnan(p):
        return ""
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def _mark(source: str, p: float) -> str:
    if p is None or math.isnan(p):
        return ""
    if source in ("Model", "Lack of Fit"):
        return "significant" if p < SIGNIFICANT else "not significant"
    return "**" if p < HIGHLY_SIGNIFICANT else "*" if p < SIGNIFICANT else ""


def _finite(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


# -- text -------------------------------------------------------------------------------------


def _coding_lines(model: QuadraticRSM) -> list[str]:
    if not model.factors:
        return ["Factors were fitted in coded units (−1 … +1)."]
    lines = []
    for letter, name in factor_letters(model).items():
        low, centre, high = factor_levels(model)[name]
        if math.isclose(high - centre, centre - low, rel_tol=1e-9):
            lines.append(f"  {letter} = ({name} − {centre:.6g}) / {high - centre:.6g}")
        else:
            lines.append(
                f"  {letter} = ({name} − {centre:.6g}) / {high - centre:.6g} above the centre, "
                f"/ {centre - low:.6g} below"
            )
    return ["Coded factors (−1 at the low, +1 at the high level):", *lines]


def equation_lines(response_name: str, coefficients: dict[str, float]) -> list[str]:
    """Design-Expert's vertical equation: ``response =``, then one signed term a line."""
    lines = [f"{response_name} ="]
    for name, value in coefficients.items():
        lines.append(f"  {value:+.6g}" if name == "intercept" else f"  {value:+.6g} * {name}")
    return lines


def coded_coefficients(model: QuadraticRSM) -> dict[str, float]:
    """``intercept`` then each term (letters) → its coefficient in coded units."""
    return dict(zip(["intercept", *model.terms_], map(float, model.coef_), strict=True))


def anova_text(model: QuadraticRSM, response_name: str = "y") -> str:
    """The ANOVA table, fit statistics and equations of ``model``, laid out like Design-Expert."""
    table = model.anova_
    labels = _source_labels(model)
    indent = {"Lack of Fit", "Pure Error", *model.terms_}
    rows = []
    for source, row in table.iterrows():
        name = ("  " if source in indent else "") + labels.get(source, source)
        rows.append(
            [
                name,
                _num(row["sum_of_squares"]),
                str(int(row["df"])),
                _num(row["mean_square"]),
                _num(row["F"]),
                _p_value(row["p"]),
                _mark(source, row["p"]),
            ]
        )
    header = ["Source", "Sum of Squares", "df", "Mean Square", "F-value", "p-value", ""]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]

    def line(cells):
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:-1], widths[1:-1], strict=True)]
        return "  ".join([first, *rest, cells[-1]]).rstrip()

    kind = model_kind(model)
    out = [
        f"Response: {response_name}",
        f"ANOVA for the {kind} model (Type III partial sums of squares)",
        "",
        line(header),
        *(line(r) for r in rows),
        "",
        "Terms: ** p < 0.01, * p < 0.05.",
    ]
    if "Lack of Fit" not in table.index:
        out.append("Lack of fit: not tested (no replicated runs, or no df left beside them).")
    stats = {label: getattr(model, attribute) for _, attribute, label in FIT_STATISTICS}
    left = ["Std. Dev.", "Mean", "C.V. %", "PRESS"]
    right = ["R²", "Adjusted R²", "Predicted R²", "Adeq Precision"]
    cells = [
        (name, _num(stats[name]) or "N/A", other, _num(stats[other]) or "N/A")
        for name, other in zip(left, right, strict=True)
    ]
    w = [max(len(c[k]) for c in cells) for k in range(4)]
    out += [""] + [
        f"{a.ljust(w[0])}  {b.rjust(w[1])}      {c.ljust(w[2])}  {d.rjust(w[3])}"
        for a, b, c, d in cells
    ]
    out += ["", "Final equation in terms of coded factors:"]
    out += equation_lines(response_name, coded_coefficients(model))
    out += _coding_lines(model)
    if model.factors:
        out += ["", "Final equation in terms of actual factors:"]
        out += equation_lines(response_name, model.actual_coefficients())
        if not all(
            math.isclose(hi - mid, mid - lo, rel_tol=1e-9) for lo, mid, hi in model.factors.values()
        ):
            out.append(
                "(the closest polynomial over the design box: a centre off the midpoint makes "
                "the coding piecewise)"
            )
    return "\n".join(out) + "\n"


# -- files ------------------------------------------------------------------------------------


def anova_frame(model: QuadraticRSM) -> pd.DataFrame:
    """The ANOVA table with a ``source`` column (``A-time_min`` style labels) and ``term``."""
    labels = _source_labels(model)
    table = model.anova_.copy()
    table.insert(0, "term", table.index)
    table.insert(0, "source", [labels.get(s, s) for s in table.index])
    return table.reset_index(drop=True)


def analysis_dict(model: QuadraticRSM, response_name: str = "y") -> dict:
    """Every number of the analysis, JSON-ready; ``null`` where a value is undefined or infinite
    (F of an exact fit: its p is 0)."""
    levels = factor_levels(model)
    anova = [
        {
            "source": row["source"],
            "term": row["term"],
            "sum_of_squares": _finite(row["sum_of_squares"]),
            "df": int(row["df"]),
            "mean_square": _finite(row["mean_square"]),
            "F": _finite(row["F"]),
            "p": _finite(row["p"]),
        }
        for _, row in anova_frame(model).iterrows()
    ]
    result = {
        "response": response_name,
        "model": model_kind(model),
        "runs": int(model.anova_.loc["Cor Total", "df"]) + 1,
        "natural_units": bool(model.factors),
        "factors": {
            name: {
                "letter": letter,
                "low": levels[name][0],
                "centre": levels[name][1],
                "high": levels[name][2],
            }
            for letter, name in factor_letters(model).items()
        },  # fmt: skip
        "terms": list(model.terms_),
        "anova": anova,
        "fit": {key: _finite(getattr(model, attribute)) for key, attribute, _ in FIT_STATISTICS},
        "coded_coefficients": coded_coefficients(model),
    }
    if model.factors:
        result["actual_coefficients"] = model.actual_coefficients()
    return result


def _write_bytes(path: Path, data: bytes) -> None:
    """Write atomically: a reader never sees a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _save_png(fig, path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=130, bbox_inches="tight")
    _write_bytes(path, buffer.getvalue())


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9.-]+", "_", name).strip("_") or "factor"


def surface_plots(
    model: QuadraticRSM,
    out_dir: Path,
    response_name: str = "y",
    design: pd.DataFrame | None = None,
) -> dict[str, list[Path]]:
    """Contour and 3D surface PNGs of the predicted response over each pair of factors (natural
    units), the other factors at their centre; ``design`` rows (natural factor columns) are
    drawn on the contours. Returns ``{"contour": [...], "surface": [...]}``, one per pair."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

    out_dir = Path(out_dir)
    names = model.factor_names_
    levels = factor_levels(model)
    letters = {name: letter for letter, name in factor_letters(model).items()}
    written: dict[str, list[Path]] = {"contour": [], "surface": []}
    for first, second in itertools.combinations(names, 2):
        u = np.linspace(levels[first][0], levels[first][2], GRID_POINTS)
        v = np.linspace(levels[second][0], levels[second][2], GRID_POINTS)
        grid_u, grid_v = np.meshgrid(u, v)
        points = np.tile([levels[n][1] for n in names], (grid_u.size, 1))
        points[:, names.index(first)] = grid_u.ravel()
        points[:, names.index(second)] = grid_v.ravel()
        z = model.predict(points).reshape(grid_u.shape)
        held = [f"{n} = {levels[n][1]:.4g}" for n in names if n not in (first, second)]
        subtitle = f" ({', '.join(held)})" if held else ""
        x_label, y_label = f"{letters[first]}: {first}", f"{letters[second]}: {second}"
        stem = f"{_slug(first)}_{_slug(second)}"

        fig = Figure(figsize=(5.6, 4.6))
        ax = fig.add_subplot()
        filled = ax.contourf(grid_u, grid_v, z, levels=12, cmap="viridis")
        lines = ax.contour(grid_u, grid_v, z, levels=filled.levels, colors="k", linewidths=0.5)
        ax.clabel(lines, fmt="%.4g", fontsize=7)
        fig.colorbar(filled, ax=ax, label=response_name)
        if design is not None and {first, second} <= set(design.columns):
            label = "runs (projected)" if held else "runs"
            ax.scatter(design[first], design[second], c="r", s=18, zorder=3, label=label)
            ax.legend(loc="best", fontsize=7)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        ax.set_title(f"{response_name}{subtitle}", fontsize=9)
        path = out_dir / f"contour_{stem}.png"
        _save_png(fig, path)
        written["contour"].append(path)

        fig = Figure(figsize=(6.0, 4.8))
        ax = fig.add_subplot(projection="3d")
        surface = ax.plot_surface(grid_u, grid_v, z, cmap="viridis", linewidth=0, alpha=0.9)
        fig.colorbar(surface, ax=ax, shrink=0.6, pad=0.12, label=response_name)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        ax.set_zlabel(response_name)
        ax.set_title(f"{response_name}{subtitle}", fontsize=9)
        path = out_dir / f"surface_{stem}.png"
        _save_png(fig, path)
        written["surface"].append(path)
    return written


def write_rsm_outputs(
    model: QuadraticRSM,
    design: pd.DataFrame | None,
    out_dir: Path,
    response_name: str = "y",
) -> dict:
    """Write ``anova.csv``, ``analysis.json`` and, with two or more factors, the contour and
    surface PNGs into ``out_dir``. Returns the paths: ``anova``, ``analysis``, ``contour``,
    ``surface`` (lists, empty for one factor)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"anova": out_dir / "anova.csv", "analysis": out_dir / "analysis.json"}
    csv_text = anova_frame(model).to_csv(index=False, na_rep="")
    _write_bytes(paths["anova"], csv_text.encode("utf-8"))
    analysis = analysis_dict(model, response_name)
    json_text = json.dumps(analysis, indent=2, ensure_ascii=False) + "\n"
    _write_bytes(paths["analysis"], json_text.encode("utf-8"))
    plots = {"contour": [], "surface": []}
    if len(model.factor_names_) >= 2:
        plots = surface_plots(model, out_dir, response_name, design)
    return {**paths, **plots}
