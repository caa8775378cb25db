"""One repose parameter set: replicate piles, their angles, a picture and the profiles."""

from __future__ import annotations

import math
import os
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import stats

from potatodem.campaign import RunStore, write_json_atomic
from potatodem.errors import PotatodemError
from potatodem.experiments.repose_angle import sector_profiles
from potatodem.workflows.common import run_provenance
from potatodem.workflows.repose import (
    FACTORS,
    HEAP_RESPONSES,
    ReposeCampaign,
    ReposeRig,
    base_values,
    measured_angle,
    scale_check,
)

PILE_PNG = "pile.png"
PROFILE_PNG = "profile.png"
PILE_COLOUR = "#9c6b3c"
FLANK_COLOUR = "#d62728"


def run_repose(
    dataset,
    preset,
    store: RunStore,
    out_dir: Path,
    results_dir: Path | None = None,
    values: dict[str, float] | None = None,
    seeds: int = 1,
    workers: int = 1,
    report: Callable[[str], None] = lambda line: None,
) -> dict:
    """Run ``seeds`` piles at ``values`` (other factors: calibrated or dataset values)."""
    started = time.perf_counter()
    base, sources = base_values(dataset, results_dir)
    point = {**base, **(values or {})}
    for name in values or {}:
        sources[name] = "set on the command line"
    rig = ReposeRig.from_dataset(dataset, preset, point)
    campaign = ReposeCampaign(store, rig, workers, report)
    angles = campaign.angles([point] * seeds, list(range(seeds)), "run")
    target, _, _ = measured_angle(dataset)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    first = campaign.outcomes[0]
    obs = first.result["observables"]
    plot_profiles(obs, out_dir / PROFILE_PNG)
    render_pile(obs, out_dir / PILE_PNG)
    n = len(angles)
    half = float(stats.t.ppf(0.975, n - 1) * angles.std(ddof=1) / math.sqrt(n)) if n > 1 else None
    result = {
        "test": "angle of repose (cylinder lifting), one parameter set",
        "preset": preset.name,
        "rig": rig.geometry.describe(rig.mix),
        "scale": scale_check(preset.name),
        "factors": {
            n: {"name": FACTORS[n][0], "value": point[n], "source": sources[n]} for n in FACTORS
        },
        "piles": [
            {
                "seed": k,
                "angle_deg": float(a),
                "interval_deg": o.result["observables"]["angle"].get("interval_deg"),
                "n_kept": o.result["observables"]["n_kept"],
                **{f: row[f] for f, _ in HEAP_RESPONSES.values()},
                "run": o.run_dir.name,
            }
            for k, (a, o, row) in enumerate(
                zip(angles, campaign.outcomes, campaign.log, strict=True)
            )
        ],
        "heap": heap_summary(campaign.log),
        "angle_deg": float(angles.mean()),
        "sd_deg": float(angles.std(ddof=1)) if n > 1 else None,
        "interval_deg": [float(angles.mean()) - half, float(angles.mean()) + half]
        if half is not None
        else obs["angle"].get("interval_deg"),
        "measured_deg": target,
        "pictures": [PILE_PNG, PROFILE_PNG],
        "provenance": run_provenance(campaign.outcomes, store),
        "wall_time_s": time.perf_counter() - started,
    }
    write_json_atomic(out_dir / "result.json", result)
    return result


def heap_summary(log: list[dict]) -> dict:
    """The heap's measures over the piles, each as its recording column would hold them:
    mean, sd (None for one pile) and n."""
    out = {}
    for column, (field_name, unit) in HEAP_RESPONSES.items():
        values = np.array([float(r[field_name]) for r in log], dtype=float)
        values = values[np.isfinite(values)]
        out[column] = {
            "unit": unit,
            "mean": float(values.mean()) if len(values) else None,
            "sd": float(values.std(ddof=1)) if len(values) > 1 else None,
            "n": int(len(values)),
        }
    return out


def _surface(obs: dict):
    xy = np.asarray(obs["sphere_xy_m"])
    top = np.asarray(obs["sphere_top_m"])
    angle = obs["angle"]
    arc = tuple(angle.get("arc_deg", (-180.0, 180.0)))
    n_sectors = len(angle.get("sector_angles_deg", [])) or (8 if arc[1] - arc[0] > 180 else 4)
    profiles = sector_profiles(xy[:, 0], xy[:, 1], top, (0.0, 0.0), n_sectors, arc_deg=arc)
    return xy, top, angle, profiles


def plot_profiles(obs: dict, path: Path) -> Path:
    """The height map's cells (distance from the axis vs height) per sector, with each
    sector's flank line and the flank band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, _, angle, profiles = _surface(obs)
    if "sector_fits" not in angle:
        raise PotatodemError(f"no angle to plot: {angle.get('error', 'the pile has no flank')}")
    fig, ax = plt.subplots(figsize=(7, 4.2))
    height = angle["pile_height_m"]
    lo, hi = (f * height for f in angle["flank_fraction"])
    ax.axhspan(lo * 1000, hi * 1000, color="0.92", label="flank band")
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(profiles)))
    fits = iter(zip(angle["sector_fits"], angle["sector_angles_deg"], strict=True))
    for k, (r, z) in enumerate(profiles):
        if len(r) == 0:
            continue
        ax.plot(r * 1000, z * 1000, ".", color=colours[k], ms=4)
        on = (z >= lo) & (z <= hi)
        if on.sum() >= 3:
            fit, deg = next(fits, (None, None))
            if fit is not None:
                rr = np.array([r[on].min(), r[on].max()])
                ax.plot(
                    rr * 1000, (fit["intercept_m"] + fit["slope"] * rr) * 1000, "-",
                    color=colours[k], lw=1.5, label=f"sector {k + 1}: {deg:.1f}°",
                )  # fmt: skip
    ax.set_xlabel("distance from the cylinder axis (mm)")
    ax.set_ylabel("surface height (mm)")
    lo_ci, hi_ci = angle["interval_deg"]
    ax.set_title(f"pile profile: {angle['angle_deg']:.1f}° (95 % CI {lo_ci:.1f}–{hi_ci:.1f}°)")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_aspect("equal", adjustable="datalim")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return path


def _save(fig, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex}.png"
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def render_pile(obs: dict, path: Path) -> Path:
    """The final pile (every sphere top as a point cloud coloured by height) with each
    sector's fitted flank drawn as a line, off screen."""
    import pyvista as pv

    xy, top, angle, _ = _surface(obs)
    cloud = pv.PolyData(np.column_stack([xy, top]) * 1000.0)
    cloud["height_mm"] = top * 1000.0
    plotter = pv.Plotter(off_screen=True, window_size=(900, 600))
    try:
        plotter.set_background("white")
        plotter.add_mesh(
            cloud, scalars="height_mm", render_points_as_spheres=True, point_size=7,
            cmap="copper", show_scalar_bar=False,
        )  # fmt: skip
        arc = angle.get("arc_deg", (-180.0, 180.0))
        n = len(angle.get("sector_fits", []))
        for k, fit in enumerate(angle.get("sector_fits", [])):
            mid = math.radians(arc[0] + (k + 0.5) * (arc[1] - arc[0]) / max(n, 1))
            height = angle["pile_height_m"]
            lo, hi = (f * height for f in angle["flank_fraction"])
            r = np.array(
                [(hi - fit["intercept_m"]) / fit["slope"], (lo - fit["intercept_m"]) / fit["slope"]]
            )
            z = fit["intercept_m"] + fit["slope"] * r
            pts = np.column_stack([r * math.cos(mid), r * math.sin(mid), z + 0.01]) * 1000.0
            plotter.add_mesh(pv.Line(pts[0], pts[1]), color=FLANK_COLOUR, line_width=5)
        plotter.add_text(
            f"angle of repose {angle.get('angle_deg', float('nan')):.1f}°",
            position="upper_left", font_size=12, color="black",
        )  # fmt: skip
        plotter.camera_position = "iso"
        plotter.reset_camera()
        from potatodem.shapes.render import screenshot

        screenshot(plotter, path)
    finally:
        plotter.close()
    return path


def summary(result: dict) -> str:
    lines = [f"angle of repose ({result['preset']} preset; {result['rig']})"]
    for pile in result["piles"]:
        lines.append(f"  seed {pile['seed']}: {pile['angle_deg']:.2f}° ({pile['n_kept']} clumps)")
    iv = result["interval_deg"]
    span = f", 95 % interval [{iv[0]:.2f}, {iv[1]:.2f}]°" if iv else ""
    lines.append(f"  mean {result['angle_deg']:.2f}°{span}; measured {result['measured_deg']:.2f}°")
    heap = [
        f"{column} {m['mean']:.3g}" + (f" ± {m['sd']:.2g}" if m["sd"] is not None else "")
        + f" {m['unit']}"
        for column, m in result.get("heap", {}).items()
        if m["mean"] is not None
    ]  # fmt: skip
    if heap:
        lines.append("  the heap (as a recording's columns would hold it): " + ", ".join(heap))
    if result.get("scale"):
        lines.append("  the rig's scale: " + result["scale"]["words"])
    return "\n".join(lines)
