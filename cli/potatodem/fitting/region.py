"""The likelihood region of two factors given one measured response, on a fitted surface.

One measured response cannot fix two coefficients: on a fitted surface it fixes a curve of
equivalent pairs (the equivalence curve, predicted = measured), which the surface's own
uncertainty and the measurement's widen into a band. A point ``x`` of the box lies in the
region when

    |predicted(x) − measured| ≤ z · sqrt(se_pred(x)² + sd_measured² / n_measured)

with ``se_pred`` the standard error of the surface's mean prediction and ``z`` = 1.96
(95 %, normal). What the data determine is the combination of the two factors along the
surface's gradient at the chosen point; what they leave open is the direction across it,
along the curve. Pure statistics: ``predict`` is any callable of an (N, 2) array of
natural values that returns the mean prediction and its standard error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from potatodem.errors import PotatodemError

Z95 = 1.96  # two-sided 95 %, normal
GRID = 81  # grid points per axis over the box
CURVE_POINTS = 41  # points of the equivalence curve's polyline, at most
GRADIENT_STEP = 1e-3  # of each axis' width, for the central difference

Predict = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def pooled_sd(groups: Sequence[Sequence[float]]) -> tuple[float, int]:
    """The pooled standard deviation of replicate groups (each the responses at one point)
    and its degrees of freedom; NaN and 0 when no group has two members."""
    ss, df = 0.0, 0
    for group in groups:
        values = np.asarray(group, dtype=float)
        if len(values) > 1:
            ss += float(np.sum((values - values.mean()) ** 2))
            df += len(values) - 1
    return (math.sqrt(ss / df) if df else float("nan")), df


def grid_axes(box: Mapping[str, tuple[float, float]], n_grid: int = GRID) -> list[np.ndarray]:
    """The two axes of the grid over ``box`` (natural units)."""
    return [np.linspace(float(low), float(high), n_grid) for low, high in box.values()]


def grid_points(box: Mapping[str, tuple[float, float]], n_grid: int = GRID) -> np.ndarray:
    """The grid's points as an (N, 2) array, the first factor fastest (rows of the second)."""
    g1, g2 = np.meshgrid(*grid_axes(box, n_grid))
    return np.column_stack([g1.ravel(), g2.ravel()])


def z_scores(
    predict: Predict, points: np.ndarray, target: float, measurement_var: float
) -> np.ndarray:
    """(predicted − target) over sqrt(se_pred² + measurement variance) at each point."""
    mean, se = (np.asarray(v, dtype=float) for v in predict(points))
    total = np.sqrt(se**2 + measurement_var)
    return (mean - target) / np.where(total > 0, total, np.nan)


def inside_mask(
    predict: Predict,
    box: Mapping[str, tuple[float, float]],
    target: float,
    measurement_var: float,
    z: float = Z95,
    n_grid: int = GRID,
) -> np.ndarray:
    """Which points of :func:`grid_points` lie in the region (a flat boolean array)."""
    return np.abs(z_scores(predict, grid_points(box, n_grid), target, measurement_var)) <= z


def _lines(a1: np.ndarray, a2: np.ndarray, field: np.ndarray, level: float) -> list[np.ndarray]:
    """The polylines where ``field`` (rows along ``a2``, columns along ``a1``) equals
    ``level``, in natural units, longest first."""
    import contourpy  # matplotlib's contouring, a dependency of the plots

    if not (np.nanmin(field) <= level <= np.nanmax(field)):
        return []
    generator = contourpy.contour_generator(a1, a2, field, line_type="Separate")
    lines = [np.asarray(line, dtype=float) for line in generator.lines(level) if len(line) > 1]
    return sorted(lines, key=len, reverse=True)


def _thin(line: np.ndarray, most: int) -> np.ndarray:
    if len(line) <= most:
        return line
    keep = np.unique(np.linspace(0, len(line) - 1, most).round().astype(int))
    return line[keep]


def _extent(points: np.ndarray, names: Sequence[str]) -> dict | None:
    if not len(points):
        return None
    return {n: [float(points[:, k].min()), float(points[:, k].max())] for k, n in enumerate(names)}


def _signed(coefficient: float, name: str, first: bool) -> str:
    sign = ("" if first else "+ ") if coefficient >= 0 else ("−" if first else "− ")
    return f"{sign}{abs(coefficient):.2f}·{name}"


def _combination(weights: Mapping[str, float], names: Sequence[str], suffix: str = "") -> str:
    return " ".join(_signed(weights[n], n + suffix, k == 0) for k, n in enumerate(names))


def likelihood_region(
    predict: Predict,
    box: Mapping[str, tuple[float, float]],
    target: float,
    measurement_var: float,
    point: Mapping[str, float],
    z: float = Z95,
    n_grid: int = GRID,
) -> dict:
    """The region, the equivalence curve with its band, and the determined combination.

    ``box``: the two factors' (low, high), natural units, in order; ``measurement_var``: the
    variance of the measured mean (sd² / n); ``point``: the chosen pair, where the gradient
    is taken. Returns a JSON-ready dict: ``grid`` (the two axes, and ``inside_rows``: one
    string of 0/1 per value of the second factor, a 1 where the point is inside),
    ``extent`` and ``fraction_of_box`` of the region, ``curve`` (the polylines of
    predicted = target, each point with the band's half-width in the response),
    ``band_edges`` (the polylines at ±z), ``determined`` (the normalised gradient, the
    combination's value and its ± half-width, the open direction) and ``words``.
    """
    names = list(box)
    if len(names) != 2:
        raise PotatodemError(f"the region is drawn over two factors, not {len(names)}")
    if not measurement_var >= 0:
        raise PotatodemError(f"the measurement's variance must be 0 or more, not {measurement_var}")
    (lo1, hi1), (lo2, hi2) = (tuple(map(float, box[n])) for n in names)
    a1, a2 = grid_axes(box, n_grid)
    shape = (len(a2), len(a1))
    grid = grid_points(box, n_grid)
    mean = np.asarray(predict(grid)[0], dtype=float)
    score = z_scores(predict, grid, target, measurement_var)
    inside = np.abs(score) <= z

    here = np.array([[float(point[names[0]]), float(point[names[1]])]])
    steps = np.array([GRADIENT_STEP * (hi1 - lo1), GRADIENT_STEP * (hi2 - lo2)])
    probes = np.vstack([here + np.diag(steps), here - np.diag(steps), here])
    probe_mean, probe_se = (np.asarray(v, dtype=float) for v in predict(probes))
    gradient = (probe_mean[:2] - probe_mean[2:4]) / (2.0 * steps)
    size = float(np.hypot(*gradient))
    at_mean = float(probe_mean[4])
    at_total = float(np.hypot(probe_se[4], math.sqrt(measurement_var)))

    curve_lines = _lines(a1, a2, (mean - target).reshape(shape), 0.0)
    curve = []
    for line in curve_lines:
        line = _thin(line, CURVE_POINTS)
        m, s = (np.asarray(v, dtype=float) for v in predict(line))
        half = z * np.sqrt(s**2 + measurement_var)
        curve.append(
            [
                {names[0]: float(x1), names[1]: float(x2), "half_width_deg": float(h)}
                for (x1, x2), h in zip(line, half, strict=True)
            ]
        )
    edges = {
        label: [
            [{names[0]: float(x1), names[1]: float(x2)} for x1, x2 in _thin(line, CURVE_POINTS)]
            for line in _lines(a1, a2, score.reshape(shape), sign * z)
        ]
        for label, sign in (("low", -1.0), ("high", 1.0))
    }
    curve_points = np.vstack(curve_lines) if curve_lines else np.empty((0, 2))
    determined = None
    if size > 0:
        u = gradient / size
        value = float(u @ here[0]) + (target - at_mean) / size
        determined = {
            "combination": {names[0]: float(u[0]), names[1]: float(u[1])},
            "value": value,
            "half_width": z * at_total / size,
            "gradient_deg_per_unit": {names[0]: float(gradient[0]), names[1]: float(gradient[1])},
            "gradient_per_box_width_deg": {
                names[0]: float(gradient[0] * (hi1 - lo1)),
                names[1]: float(gradient[1] * (hi2 - lo2)),
            },
            "open_direction": {names[0]: float(-u[1]), names[1]: float(u[0])},
        }
        scaled = gradient * np.array([hi1 - lo1, hi2 - lo2])
        scaled = scaled / float(np.hypot(*scaled))
        determined["scaled_combination"] = {names[0]: float(scaled[0]), names[1]: float(scaled[1])}
        span = abs(u[0]) * (hi1 - lo1) + abs(u[1]) * (hi2 - lo2)
        determined["box_span"] = float(span)
        determined["wider_than_box"] = bool(2.0 * determined["half_width"] >= span)
    region_points = grid[inside]
    out = {
        "factors": names,
        "box": {n: list(map(float, box[n])) for n in names},
        "target": float(target),
        "measurement_var_deg2": float(measurement_var),
        "z": float(z),
        "rule": (
            f"|predicted − measured| ≤ {z:g} · sqrt(se_pred² + sd_measured² / n_measured), "
            "se_pred the fitted surface's standard error of the mean prediction"
        ),
        "grid": {
            names[0]: a1.tolist(),
            names[1]: a2.tolist(),
            "inside_rows": ["".join(map(str, row)) for row in inside.reshape(shape).astype(int)],
        },
        "fraction_of_box": float(inside.mean()),
        "extent": _extent(region_points, names),
        "predicted_range_deg": [float(np.nanmin(mean)), float(np.nanmax(mean))],
        "at_point": {
            **{n: float(here[0, k]) for k, n in enumerate(names)},
            "predicted_deg": at_mean,
            "se_pred_deg": float(probe_se[4]),
            "half_width_deg": z * at_total,
        },
        "curve": curve,
        "curve_extent": _extent(curve_points, names),
        "band_edges": edges,
        "determined": determined,
    }
    out["words"] = region_words(out)
    return out


def region_words(region: dict) -> list[str]:
    """Which combination the data fix and which they leave open, in a few sentences."""
    names, words = region["factors"], []
    det = region["determined"]
    if det is None:
        words.append(
            "the surface is flat at the chosen point: the measurement fixes no combination "
            f"of {names[0]} and {names[1]}"
        )
    else:
        combo = _combination(det["combination"], names)
        scaled = _combination(det["scaled_combination"], names, "′")
        along = "along the curve" if region["curve_extent"] else "across the gradient"
        words.append(
            f"the data fix {combo} to {det['value']:.4g} ± {det['half_width']:.2g} "
            f"({region['z']:g}·σ, σ from the surface's prediction and the measurement; in box "
            f"widths {scaled}, with X′ the factor over its box width); they leave "
            f"{_combination(det['open_direction'], names)} ({along}) open"
        )
        if det["wider_than_box"]:
            words.append(
                "that ± is wider than the box along the same direction: inside the box the "
                "measurement fixes no combination of the two"
            )
    ce = region["curve_extent"]
    if ce:
        words.append(
            f"along the equivalence curve {names[0]} runs from {ce[names[0]][0]:.3g} to "
            f"{ce[names[0]][1]:.3g} with {names[1]} from {ce[names[1]][0]:.3g} to "
            f"{ce[names[1]][1]:.3g}: every such pair gives the measured "
            f"{region['target']:g} on the surface"
        )
    else:
        low, high = region["predicted_range_deg"]
        words.append(
            f"the surface does not reach {region['target']:g} inside the box (it predicts "
            f"{low:.2f} to {high:.2f}): there is no equivalence curve in the box, only the band "
            "of pairs that come within the uncertainty of it"
        )
    ext = region["extent"]
    if ext:
        words.append(
            f"the region covers {region['fraction_of_box']:.0%} of the box: {names[0]} "
            f"{ext[names[0]][0]:.3g} to {ext[names[0]][1]:.3g}, {names[1]} "
            f"{ext[names[1]][0]:.3g} to {ext[names[1]][1]:.3g}"
        )
    else:
        words.append("no pair of the box comes within the band: the region is empty")
    return words


# -- several recorded responses together ------------------------------------------------

CHI2_2DOF_95 = 5.991  # chi-square quantile, 2 dof, 95 %: the joint region of the pair
CHI2_1DOF_95 = 3.841  # 1 dof, 95 %: each factor's profile interval
UNDETERMINED_FRACTION = 0.9  # an interval spanning this much of its box determines nothing


def joint_region(
    predicts: Mapping[str, Predict],
    targets: Mapping[str, tuple[float, float]],
    box: Mapping[str, tuple[float, float]],
    n_grid: int = GRID,
    labels: Mapping[str, str] | None = None,
) -> dict:
    """The pairs of the box consistent with several recorded responses at once.

    ``predicts``: per response, the fitted model's mean prediction and its standard error
    over (N, 2) natural values; ``targets``: per response, (measured mean, variance of that
    mean). The responses are taken as independent; each point's misfit is

        chi²(x) = Σ_k (predicted_k(x) − measured_k)² / (se_pred_k(x)² + var_k)

    The joint 95 % region is chi²(x) − min chi² ≤ 5.99 (2 dof, likelihood ratio); each
    factor's 95 % interval is where its profile (chi² minimised over the other factor)
    lies within 3.84 of the minimum. An interval that spans at least 90 % of its box is
    said to be not determined. ``labels`` names the responses in the words (default: their
    keys). ``consistent`` says whether the best pair reproduces every
    response within its 95 % band (chi² at the best pair ≤ the 95 % quantile with one dof
    per response beyond the two fitted). Returns a JSON-ready dict with ``words``.
    """
    names = list(box)
    if len(names) != 2:
        raise PotatodemError(f"the region is drawn over two factors, not {len(names)}")
    if set(predicts) != set(targets) or not predicts:
        raise PotatodemError("every response needs its model and its measured value")
    a1, a2 = grid_axes(box, n_grid)
    shape = (len(a2), len(a1))
    grid = grid_points(box, n_grid)
    chi2 = np.zeros(len(grid))
    per = {}
    for name, predict in predicts.items():
        target, var = targets[name]
        if not var >= 0:
            raise PotatodemError(f"the variance of {name}'s measured mean must be 0 or more")
        z = z_scores(predict, grid, float(target), float(var))
        per[name] = z
        chi2 = chi2 + z**2
    best = int(np.nanargmin(chi2))
    delta = (chi2 - chi2[best]).reshape(shape)
    inside = delta <= CHI2_2DOF_95
    intervals = {}
    for k, n in enumerate(names):
        axis = a1 if k == 0 else a2
        profile = np.nanmin(delta, axis=0 if k == 0 else 1)  # over the other factor
        within = axis[profile <= CHI2_1DOF_95]
        low, high = float(within.min()), float(within.max())
        width = float(box[n][1]) - float(box[n][0])
        fraction = (high - low) / width if width > 0 else 1.0
        intervals[n] = {
            "interval": [low, high],
            "fraction_of_range": fraction,
            "determined": bool(fraction < UNDETERMINED_FRACTION),
            "at_box_edge": bool(
                low <= float(box[n][0]) + 1e-12 or high >= float(box[n][1]) - 1e-12
            ),
        }
    extra = len(predicts) - 2
    from scipy import stats

    limit = float(stats.chi2.ppf(0.95, max(extra, 1)))
    out = {
        "factors": names,
        "responses": list(predicts),
        "labels": {n: (labels or {}).get(n, n) for n in predicts},
        "box": {n: list(map(float, box[n])) for n in names},
        "targets": {n: {"mean": float(t[0]), "variance": float(t[1])} for n, t in targets.items()},
        "rule": (
            "chi² = Σ (predicted − measured)² / (se_pred² + sd² / n) over the recorded "
            f"responses, taken independent; the pair's region chi² − min ≤ {CHI2_2DOF_95:g} "
            f"(2 dof, 95 %), each factor's interval its profile within {CHI2_1DOF_95:g}"
        ),
        "grid": {
            names[0]: a1.tolist(),
            names[1]: a2.tolist(),
            "inside_rows": ["".join(map(str, row)) for row in inside.astype(int)],
        },
        "fraction_of_box": float(inside.mean()),
        "best": {
            **{n: float(grid[best, k]) for k, n in enumerate(names)},
            "chi2": float(chi2[best]),
            "z": {n: float(per[n][best]) for n in predicts},
        },
        "consistent": bool(chi2[best] <= limit),
        "consistency_limit": limit,
        "intervals": intervals,
    }
    out["words"] = joint_words(out)
    return out


def joint_words(joint: dict) -> list[str]:
    """What the recorded responses together determine, in a few sentences."""
    names, words = joint["factors"], []
    labels = joint.get("labels", {})
    named = [labels.get(n, n) for n in joint["responses"]]
    responses = ", ".join(named[:-1]) + " and " + named[-1] if len(named) > 1 else named[0]
    verb = "together determine" if len(named) > 1 else "determines"
    fails = "together do not determine" if len(named) > 1 else "does not determine"
    for n in names:
        iv = joint["intervals"][n]
        low, high = iv["interval"]
        if iv["determined"]:
            words.append(
                f"{responses} {verb} {n} to [{low:.3g}, {high:.3g}] (95 %, "
                f"{iv['fraction_of_range']:.0%} of its box)"
                + (": the interval reaches the box's edge" if iv["at_box_edge"] else "")
            )
        else:
            words.append(
                f"{responses} {fails} {n}: its 95 % interval "
                f"[{low:.3g}, {high:.3g}] spans {iv['fraction_of_range']:.0%} of its box"
            )
    best = joint["best"]
    if not joint["consistent"]:
        words.append(
            f"no pair of the box reproduces every recorded response (chi² {best['chi2']:.1f} "
            f"at the best pair, above {joint['consistency_limit']:.2f}): the model and the "
            "recordings disagree, and the region is only as good as the model"
        )
    return words
