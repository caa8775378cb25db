"""``potatodem diagnose``: the whole diagnosis of a dataset, written as ``diagnosis.json``,
a plain-language statement and before/after residual plots."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from potatodem.campaign import RunStore, write_json_atomic, write_text_atomic
from potatodem.diagnosis import drop_diag, drop_model
from potatodem.diagnosis.catalogue import get_effect
from potatodem.diagnosis.recordings import load_drop
from potatodem.presets import Preset

VERDICTS = ("missing-physics", "measurement-issue", "no-evidence", "unexplained")


def _param_text(name: str, p: dict) -> str:
    lo, hi = p["interval_95"]
    scale, unit = (1000.0, " mm") if name == "datum_offset" else (1.0, "")
    label = {
        "theta": "log10 gamman",
        "datum_offset": "height datum offset",
        "scale_factor": "camera scale factor",
        "time_scale_factor": "time-base factor",
        "drift": "restitution drift per hour",
    }.get(name, name)

    def f(v):
        return "open" if v is None else f"{v * scale:.4g}"

    return f"{label} {p['value'] * scale:.4g}{unit} [{f(lo)}, {f(hi)}]"


def verdict_of(selection: dict) -> str:
    accepted = selection["accepted"]
    if accepted:
        kinds = {get_effect(a).kind for a in accepted}
        return "missing-physics" if "contact" in kinds else "measurement-issue"
    return "unexplained" if selection["mismatches"] else "no-evidence"


def statement(selection: dict, problem: drop_diag.Problem) -> str:
    base = selection["baseline"]
    _, _, held = problem.split()
    held_txt = ", ".join(f"{h:g}" for h in held)
    lines = []
    sig = selection["mismatches"]
    if sig:
        top = sig[0]
        lines.append(
            f"The calibrated drop model ({drop_model.BASE.describe(base.x[0])}, refitted) "
            f"misses the recordings in {len(sig)} view(s); the strongest: {top['view']} "
            f"(p = {top.get('p_holm', top['p']):.3g} after Holm)."
        )
    else:
        lines.append(
            f"The calibrated drop model ({drop_model.BASE.describe(base.x[0])}, refitted) "
            "leaves no residual view significant at 5 % (bootstrap, Holm)."
        )
    by_id = {c["id"]: c for c in selection["candidates"]}
    for a in selection["accepted"]:
        c = by_id[a]
        e = get_effect(a)
        params = "; ".join(_param_text(n, p) for n, p in c["parameters"].items())
        lines.append(
            f"It is explained by {e.name.lower()} ({e.kind}): {params}. BIC fell by "
            f"{c['delta_bic']:.1f}; the held-out {held_txt} mm rebound error fell from "
            f"{c['heldout_before']['rebound_mm']:.1f} to {c['heldout_after']['rebound_mm']:.1f} mm "
            f"(all components: {c['heldout_improvement']:.0%} better)."
        )
    for a, b in selection["ties"]:
        lines.append(
            f"{a} and {b} explain the data equally well (BIC within {drop_diag.TIE_BIC:g}): "
            f"they cannot be told apart here. {get_effect(a).separates_from}"
        )
    if not selection["accepted"]:
        if sig:
            best = selection["candidates"][0] if selection["candidates"] else None
            lines.append(
                "No candidate passes the gate"
                + (f"; the closest, {best['id']}: {best['reason']}." if best else ".")
            )
        else:
            lines.append("No evidence of missing physics.")
        det = [
            f"{k} {v * (1000 if k == 'height-datum' else 1):.3g}"
            + (" mm" if k == "height-datum" else "")
            for k, v in selection["smallest_detectable"].items()
            if v is not None
        ]
        if det:
            lines.append(
                "The smallest departures these recordings would have detected (BIC gain "
                f"{drop_diag.GATE_BIC:g}): " + ", ".join(det) + "."
            )
    for c, why in selection["not_testable"].items():
        lines.append(f"Not tested: {c} ({why}).")
    return " ".join(lines)


def confirm(problem, rig, selection, report) -> dict | None:
    """Direct LIGGGHTS runs at the accepted contact model's fitted parameter, compared with
    the grid's interpolation at every recorded release height."""
    contact = [a for a in selection["accepted"] if a in drop_diag.CONTACT]
    if not contact:
        return None
    model = drop_diag.CONTACT[contact[0]]
    theta = float(selection["final"].params()["theta"])
    heights = np.sort(problem.obs.table["height_m"].unique())
    outcomes = rig.run([rig.spec(model, theta, h) for h in heights])
    grid = problem.grids[model.id]
    rows = []
    for h, o in zip(heights, outcomes, strict=True):
        direct = drop_model.normalise(o.result["observables"]["track"], h)
        rows.append(
            {
                "height_mm": float(h * 1000),
                "run": o.run_dir.name,
                "ratio_direct": direct["ratio"],
                "ratio_grid": float(grid.at("ratio", h, theta)[0]),
                "rebound_direct": direct["rebound"],
                "rebound_grid": float(grid.at("rebound", h, theta)[0]),
            }
        )
    worst = max(abs(r["ratio_direct"] - r["ratio_grid"]) for r in rows)
    report(f"confirmed with {len(rows)} direct LIGGGHTS runs: ratio within {worst:.4f} of the grid")
    return {"model": model.id, "theta": theta, "runs": rows, "max_ratio_difference": worst}


def residual_plot(problem, selection, path: Path) -> Path:
    from potatodem.plots import _save, plt

    comps = problem.obs.components
    fig, axes = plt.subplots(1, len(comps), figsize=(3.2 * len(comps), 3.2), squeeze=False)
    x = problem.obs.table["release_height_mm"].to_numpy(float)
    base, final = selection["baseline"], selection["final"]
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-6, 6, len(x))
    for ax, c in zip(axes[0], comps, strict=True):
        ax.axhline(0, color="0.6", lw=0.8)
        ax.scatter(x + jitter, base.z[c], s=12, color="0.55", label="baseline")
        if selection["accepted"]:
            ax.scatter(
                x - jitter,
                final.z[c],
                s=12,
                color="tab:red",
                label="+ " + ", ".join(selection["accepted"]),
            )
        ax.set_title(drop_model.COMPONENT_LABELS[c], fontsize=8)
        ax.set_xlabel("release height (mm)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel("residual / recording noise", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("drop test: residuals before and after the diagnosis", fontsize=9)
    _save(fig, path)
    plt.close(fig)
    return path


def _views_json(rows):
    return [{k: v for k, v in r.items() if k != "key"} for r in rows]


def diagnose_dataset(
    dataset,
    preset: Preset,
    store: RunStore,
    out_dir: Path,
    workers: int = 1,
    bootstrap: int = 499,
    seed: int = 0,
    report=lambda line: None,
) -> dict:
    started = time.perf_counter()
    obs = load_drop(dataset)
    report(f"drop test: {obs.source}")
    rig = drop_model.DropRig(dataset, preset, store, workers, report)
    heights = np.sort(obs.table["height_m"].unique())
    grids = {drop_model.BASE.id: rig.grid(drop_model.BASE, heights)}
    if heights.size >= 3:
        grids[drop_model.STIFFNESS.id] = rig.grid(drop_model.STIFFNESS, heights)
    problem = drop_diag.Problem(obs, grids, np.random.default_rng(seed), bootstrap)
    selection = drop_diag.select(problem, report)
    confirmation = confirm(problem, rig, selection, report)
    verdict = verdict_of(selection)
    text = statement(selection, problem)
    out_dir.mkdir(parents=True, exist_ok=True)
    plot = residual_plot(problem, selection, out_dir / "residuals.png")
    base = selection["baseline"]
    result = {
        "verdict": verdict,
        "statement": text,
        "accepted": selection["accepted"],
        "mismatches": _views_json(selection["mismatches"]),
        "views": _views_json(selection["located"]),
        "views_after": _views_json(selection["final_views"]),
        "candidates": selection["candidates"],
        "ties": selection["ties"],
        "not_testable": selection["not_testable"],
        "smallest_detectable": selection["smallest_detectable"],
        "confirmation": confirmation,
        "baseline": {
            "model": drop_model.BASE.describe(base.x[0]),
            "restitution": float(base.x[0]),
            "chi2": base.chi2,
            "n": base.n,
            "bic": base.bic,
        },
        "final": {
            "effects": list(selection["final"].effects),
            "fit": selection["final"].params(),
            "chi2": selection["final"].chi2,
            "bic": selection["final"].bic,
        },
        "gate": {
            "delta_bic_min": drop_diag.GATE_BIC,
            "heldout_improvement_min": drop_diag.GATE_HELDOUT,
            "heldout_heights_mm": problem.split()[2],
            "alpha_holm": drop_diag.ALPHA,
            "bootstrap": bootstrap,
        },
        "observations": {
            "test": "drop",
            "level": obs.level,
            "source": obs.source,
            "noise_sd": obs.sigma,
            "trials": int(len(obs.table)),
        },
        "grids": {
            k: {
                "parameter": g.model.parameter,
                "values": [float(v) for v in g.theta],
                "heights_mm": [float(h * 1000) for h in g.heights_m],
                "runs": g.runs,
            }
            for k, g in grids.items()
        },
        "dataset": dataset.name,
        "preset": preset.name,
        "files": {"plot": plot.name, "statement": "diagnosis.txt"},
        "wall_time_s": time.perf_counter() - started,
    }
    write_text_atomic(out_dir / "diagnosis.txt", text + "\n")
    write_json_atomic(out_dir / "diagnosis.json", result)
    return result
