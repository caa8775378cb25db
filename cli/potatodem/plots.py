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
