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


def friction_plot(result: dict, path: Path) -> None:
    """Inclined plane: onset angle vs coefficient (left) and one replicate's trace (right)."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.4))
    friction_onset_panel(ax, result)
    friction_trace_panel(bx, result)
    _save(fig, path)


def friction_onset_panel(ax, result: dict) -> None:
    """Replicate onsets and their mean ± sd per coefficient, the tan-linear fit, the plain
    tan(alpha) line, the measured angle with the replicate-sd band, the calibrated value."""
    sweep = result["sweep"]
    cal = result["calibrated"]
    m = result["measured"]
    sym = cal["symbol"]
    used = {p["coefficient"] for p in sweep["points"]}
    for p in sweep["all_points"]:
        colour = "C0" if p["coefficient"] in used else "0.65"
        ax.plot(
            [p["coefficient"]] * len(p["onset_angles_deg"]),
            p["onset_angles_deg"],
            ".",
            color=colour,
            alpha=0.6,
        )
        ax.errorbar(
            p["coefficient"],
            p["onset_angle_mean_deg"],
            yerr=np.nan_to_num(p["onset_angle_sd_deg"]),
            fmt="o",
            color=colour,
            capsize=3,
        )
    lo, hi = sweep["fit_window"]
    grid = np.linspace(lo, hi, 200)
    tan_fit = np.polynomial.polynomial.polyval(grid, result["fit"]["coefficients_ascending"])
    ax.plot(
        grid,
        np.degrees(np.arctan(tan_fit)),
        "-",
        color="C0",
        label=f"fit tan(onset) = a + b·{sym}, R² = {result['fit']['r2']:.4f}",
    )
    ax.plot(grid, np.degrees(np.arctan(grid)), "--", color="0.4", label=f"plain tan(onset) = {sym}")
    conf = result["confirmation"]
    band = conf["tolerance_deg"]
    what = (
        "replicate sd"
        if conf["replicate_sd_deg"] >= conf["angle_resolution_deg"]
        else "reading resolution"
    )
    ax.axhspan(
        m["angle_deg"] - band,
        m["angle_deg"] + band,
        color="C1",
        alpha=0.2,
        label=f"measured ± {band:.2f}° ({what}; no measured sd)",
    )
    ax.axhline(m["angle_deg"], color="C1", label=f"measured atan({m['coefficient']:g})")
    if cal["interval_replicate_sd"]:
        ax.axvspan(*cal["interval_replicate_sd"], color="C2", alpha=0.15)
    ax.axvline(cal["value"], color="C2", label=f"calibrated {sym} = {cal['value']:.4f}")
    ax.errorbar(
        conf["coefficient"],
        conf["onset_angle_mean_deg"],
        yerr=np.nan_to_num(conf["onset_angle_sd_deg"]),
        fmt="s",
        color="C3",
        capsize=3,
        label="confirmation",
    )
    ax.set_xlabel(f"tuber–steel {sym} (LIGGGHTS)")
    ax.set_ylabel("plane angle at onset (°)")
    ax.set_title(f"Inclined plane, {result['mode']} ({result['preset']} preset)")
    ax.legend(fontsize=7)


def friction_trace_panel(ax, result: dict) -> None:
    """Plane angle and in-plane displacement of the centre of mass against time, one run."""
    trace = result["trace"]
    t = np.asarray(trace["time_s"])
    ax.plot(t, trace["angle_deg"], color="C0", label="plane angle")
    ax.set_xlabel("time since the tilt started (s)")
    ax.set_ylabel("plane angle (°)", color="C0")
    ax.axvline(trace["onset_time_s"], color="C3", ls=":", label="onset")
    ax.axhline(trace["onset_angle_deg"], color="C3", ls=":")
    twin = ax.twinx()
    twin.plot(t, trace["moved_mm"], color="C1", label="moved along the plate")
    twin.plot(t, trace["downhill_mm"], color="C1", ls="--", label="downhill")
    twin.axhline(trace["onset_distance_mm"], color="C1", ls=":", lw=0.8)
    twin.set_ylabel("centre-of-mass displacement (mm)", color="C1")
    if max(trace["rotation_deg"]) > 0:
        rot = ax.twinx()
        rot.spines["right"].set_position(("axes", 1.12))
        rot.plot(t, trace["rotation_deg"], color="C2", lw=0.8, label="rotation")
        rot.set_ylabel("rotation since settled (°)", color="C2")
    ax.set_title(
        f"Replicate {trace['replicate']} at {result['calibrated']['symbol']} = "
        f"{trace['coefficient']:.4f}: onset {trace['onset_angle_deg']:.2f}°"
    )
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7, loc="upper left")
    # the onset happens in the last tenths of a degree: zoom on displacement vs angle there
    angle = np.asarray(trace["angle_deg"])
    near = angle >= trace["onset_angle_deg"] - 1.0
    if near.sum() > 2:
        inset = ax.inset_axes([0.42, 0.12, 0.3, 0.32])
        inset.plot(angle[near], np.asarray(trace["moved_mm"])[near], color="C1")
        inset.axhline(trace["onset_distance_mm"], color="C1", ls=":", lw=0.8)
        inset.axvline(trace["onset_angle_deg"], color="C3", ls=":")
        inset.set_xlabel("plane angle (°)", fontsize=6)
        inset.set_ylabel("moved (mm)", fontsize=6)
        inset.tick_params(labelsize=6)


def pareto_plot(effects, path: Path) -> None:
    """Pareto chart of the standardized effects |t| of a screen, largest first, coloured by
    sign, with the two-sided t limits at 0.05 and 0.01 on the error df.

    ``effects``: a ``ScreeningResult`` or its ``effects`` table (columns ``t``; attrs
    ``error_df``).
    """
    from scipy import stats

    table = getattr(effects, "effects", effects)
    error_df = table.attrs["error_df"]
    order = table["t"].abs().sort_values()
    fig, ax = plt.subplots(figsize=(6.4, 0.45 * len(order) + 1.6))
    colours = ["C3" if table.loc[name, "t"] > 0 else "C0" for name in order.index]
    ax.barh(list(order.index), order.to_numpy(), color=colours)
    for alpha, style in ((0.05, "--"), (0.01, ":")):
        limit = stats.t.ppf(1.0 - alpha / 2.0, error_df)
        ax.axvline(limit, color="k", linestyle=style, label=f"t limit, p = {alpha:g} ({limit:.3g})")
    ax.bar_label(ax.containers[0], fmt="%.2f", padding=2, fontsize=8)
    ax.set_xlabel(f"standardized effect |t| (error df = {error_df})")
    ax.set_title("Pareto chart of main effects (red: positive, blue: negative)")
    ax.legend(loc="lower right", fontsize=8)
    _save(fig, path)


def _columns(joint: dict) -> list[str]:
    """The recording's names of the joint block's heap measures."""
    labels = joint.get("labels", {})
    return [labels.get(r, r) for r in joint["responses"][1:]]


def region_plot(
    block: dict, path: Path, runs: list[dict] | None = None, joint: dict | None = None
) -> None:
    """The likelihood region of two factors (shaded), the equivalence curve (solid), the
    band's edges (dashed), the card's pair (star) and, when given, the runs' pairs and the
    joint region of the angle with the heap's measures (hatched, outlined).

    ``block``: a ``region`` block of a repose result (:mod:`potatodem.fitting.region`);
    ``joint``: its ``joint`` block (:func:`potatodem.fitting.region.joint_region`).
    """
    x, y = block["factors"]
    a1, a2 = np.asarray(block["grid"][x]), np.asarray(block["grid"][y])
    inside = np.array([[c == "1" for c in row] for row in block["grid"]["inside_rows"]])
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.contourf(a1, a2, inside.astype(float), levels=[0.5, 1.5], colors=["C0"], alpha=0.25)
    for k, line in enumerate(block["curve"]):
        label = "equivalence curve (predicted = measured)" if k == 0 else None
        ax.plot([p[x] for p in line], [p[y] for p in line], "C0-", lw=2, label=label)
    first = True
    for lines in block["band_edges"].values():
        for line in lines:
            label = f"band edge (±{block['z']:g}·σ)" if first else None
            ax.plot([p[x] for p in line], [p[y] for p in line], "C0--", lw=1, label=label)
            first = False
    if runs:
        ax.plot(
            [r[x] for r in runs],
            [r[y] for r in runs],
            "k.",
            ms=5,
            label="the model's runs (X5, X6)",
        )
    if joint:
        j1, j2 = np.asarray(joint["grid"][x]), np.asarray(joint["grid"][y])
        both = np.array([[c == "1" for c in row] for row in joint["grid"]["inside_rows"]])
        ax.contourf(j1, j2, both.astype(float), levels=[0.5, 1.5], colors=["none"], hatches=["//"])
        ax.contour(j1, j2, both.astype(float), levels=[0.5], colors=["C3"], linewidths=1.5)
        ax.plot([], [], "C3-", lw=1.5, label="with " + ", ".join(_columns(joint)) + " (95 %)")
    card = block["card"]
    ax.plot(card[x], card[y], "r*", ms=14, label="the card's pair")
    ax.set_xlim(a1[0], a1[-1])
    ax.set_ylim(a2[0], a2[-1])
    ax.set_xlabel(f"{x} (natural units)")
    ax.set_ylabel(f"{y} (natural units)")
    held = ", ".join(f"{n} = {v:g}" for n, v in block.get("held", {}).items())
    ax.set_title(
        f"Likelihood region for {block['target']:g}° (shaded, {block['fraction_of_box']:.0%} of "
        f"the box){', ' + held if held else ''}",
        fontsize=9,
    )
    ax.legend(loc="best", fontsize=7)
    _save(fig, path)
