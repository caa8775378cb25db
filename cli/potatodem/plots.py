"""PNG plots of calibration results (matplotlib, no display needed)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> None:
    """Save atomically: a reader never sees a half-written PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def restitution_plot(result: dict, path: Path) -> None:
    """Sweep points, quadratic fit, measured band and calibrated e; validation bars."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    sweep = result["sweep"]
    every = sweep["all_points"]
    used = sweep["points"]
    ax.plot(
        [p["restitution"] for p in every],
        [p["rebound_mm"] for p in every],
        "o",
        color="0.7",
        label="all sweep runs",
    )
    ax.plot(
        [p["restitution"] for p in used],
        [p["rebound_mm"] for p in used],
        "o",
        color="C0",
        label="runs in the fit",
    )
    lo, hi = sweep["fit_window"]
    e = np.linspace(lo, hi, 200)
    coef = result["fit"]["coefficients_ascending"]
    ax.plot(
        e,
        np.polynomial.polynomial.polyval(e, coef),
        "-",
        color="C0",
        label=f"quadratic fit, R² = {result['fit']['r2']:.4f}",
    )
    m = result["measured"]
    ax.axhspan(
        m["rebound_mean_mm"] - m["rebound_sd_mm"],
        m["rebound_mean_mm"] + m["rebound_sd_mm"],
        color="C1",
        alpha=0.2,
        label="measured ± sd",
    )
    ax.axhline(m["rebound_mean_mm"], color="C1")
    cal = result["calibrated"]
    ax.axvspan(*cal["interval_measured_sd"], color="C2", alpha=0.15)
    ax.axvline(cal["value"], color="C2", label=f"calibrated e = {cal['value']:.4f}")
    ax.set_xlabel("tuber–steel pair restitution e (LIGGGHTS)")
    ax.set_ylabel(f"rebound height at {m['release_height_mm']:g} mm drop (mm)")
    ax.set_title(f"Drop test sweep ({result['preset']} preset)")
    ax.legend(fontsize=8)

    rows = sorted(
        [result["confirmation"], *result["validation"]], key=lambda r: r["release_height_mm"]
    )
    x = np.arange(len(rows))
    bx.bar(
        x - 0.2,
        [r["measured_rebound_mm"] for r in rows],
        0.4,
        yerr=[r["measured_sd_mm"] for r in rows],
        capsize=4,
        label="measured (mean ± sd)",
        color="C1",
    )
    bx.bar(
        x + 0.2,
        [r["simulated_rebound_mm"] for r in rows],
        0.4,
        label=f"LIGGGHTS, e = {cal['value']:.4f}",
        color="C0",
    )
    for xi, r in zip(x, rows, strict=True):
        bx.text(
            xi + 0.2,
            r["simulated_rebound_mm"],
            f"{100 * r['relative_error']:+.1f}%",
            ha="center",
            va="bottom",
            fontsize=8,
        )
    bx.set_xticks(x, [f"{r['release_height_mm']:g} mm" for r in rows])
    bx.set_xlabel("release height")
    bx.set_ylabel("rebound height (mm)")
    bx.set_title("Confirmation and validation")
    bx.legend(fontsize=8, loc="upper left")
    _save(fig, path)


def guide_plot(result: dict, path: Path) -> None:
    """Pendulum (guide) calibration: H1(e) and H2(e) sweeps with their fits, the measured
    bands and the three estimates; measured and simulated rises at every height."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    sweep = result["sweep"]
    points = sweep["points"]
    lo, hi = sweep["fit_window"]
    e = np.linspace(lo, hi, 200)
    m = result["measured"]
    cal = result["calibrated"]
    estimates = (
        ("h1_only", "e from H1 alone", "C3", cal["h1_only"]["interval_measured_sd"]),
        ("h2_only", "e from H2 alone", "C4", cal["h2_only"]["interval_measured_sd"]),
        ("joint", "joint e", "C2", cal["joint"]["interval_delta_chi2_1"]),
    )
    for ax, key, name, fit_key in (
        (axes[0, 0], "target_rise", "H2 (target)", "target_rise"),
        (axes[0, 1], "striker_rise", "H1 (striker)", "striker_rise"),
    ):
        fit = result["fits"][fit_key]
        ax.plot(
            [p["restitution"] for p in points],
            [p[f"{key}_mm"] for p in points],
            "o",
            color="C0",
            label="guide runs",
        )
        ax.plot(
            e,
            np.polynomial.polynomial.polyval(e, fit["coefficients_ascending"]),
            "-",
            color="C0",
            label=f"quadratic fit, R² = {fit['r2']:.4f}",
        )
        mean, sd = m[f"{key}_mean_mm"], m[f"{key}_sd_mm"]
        ax.axhspan(mean - sd, mean + sd, color="C1", alpha=0.25, label="measured ± sd")
        ax.axhline(mean, color="C1")
        for est_key, label, colour, interval in estimates:
            value = cal[est_key]["value"]
            ax.axvspan(*interval, color=colour, alpha=0.12)
            ax.axvline(value, color=colour, ls="--", label=f"{label} = {value:.3f}")
        ax.set_xlabel("tuber–tuber pair restitution e (LIGGGHTS)")
        ax.set_ylabel(f"{name} rise at H0 = {m['release_height_mm']:g} mm (mm)")
        ax.set_title(f"{name}: sweep ({result['preset']} preset)")
        ax.legend(fontsize=7)

    rows = sorted(result["validation"], key=lambda r: r["release_height_mm"])
    x = np.arange(len(rows))
    for ax, who, name in (
        (axes[1, 0], "target", "H2 (target)"),
        (axes[1, 1], "striker", "H1 (striker)"),
    ):
        ax.bar(
            x - 0.2,
            [r[f"measured_{who}_rise_mm"] for r in rows],
            0.4,
            yerr=[r[f"measured_{who}_sd_mm"] for r in rows],
            capsize=4,
            color="C1",
            label="measured (mean ± sd)",
        )
        ax.bar(
            x + 0.2,
            [r[f"simulated_{who}_rise_mm"] for r in rows],
            0.4,
            color="C0",
            label=f"guide, joint e = {cal['value']:.3f}",
        )
        for xi, r in zip(x, rows, strict=True):
            ax.text(
                xi + 0.2,
                r[f"simulated_{who}_rise_mm"],
                f"{100 * r[f'{who}_relative_error']:+.1f}%",
                ha="center",
                va="bottom",
                fontsize=8,
            )
        ax.set_xticks(x, [f"{r['release_height_mm']:g} mm" for r in rows])
        ax.set_xlabel("release height H0")
        ax.set_ylabel(f"{name} rise (mm)")
        ax.set_title(f"Validation: {name}")
        ax.legend(fontsize=8, loc="upper left")
    agree = "overlap" if result["consistency"]["overlap"] else "do not overlap"
    fig.suptitle(f"Tuber–tuber restitution: the H1-only and H2-only estimates {agree}", fontsize=11)
    fig.tight_layout()
    _save(fig, path)
