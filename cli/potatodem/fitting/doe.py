"""The study's design-of-experiments route, pure statistics (no simulation).

Plackett-Burman screening → steepest ascent → Box-Behnken response surface → optimisation to a
target response. The response is a callable of the natural factor values or a table column;
nothing here runs LIGGGHTS. Coded units are −1 / 0 / +1; natural units are the factors' own.

The two designs come from pyDOE3: ``pbdesign(11)`` for the 12-run Plackett-Burman (Plackett &
Burman 1946) and ``bbdesign(3, center=…)`` for the three-factor Box-Behnken (Box & Behnken
1960). pyDOE3 writes the 12-run matrix in Paley's cyclic form; its columns reversed and signs
flipped are Plackett & Burman's own table (the cyclic shifts of ``+ + − + + + − − − + −``, then
the all-minus run), so the factors take its first columns and the runs its published order.
The tests prove both designs orthogonal and balanced.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize

from potatodem.errors import PotatodemError
from potatodem.fitting.anova import cv_percent, f_row, term_anova

PB12_GENERATOR = (1, 1, -1, 1, 1, 1, -1, -1, -1, 1, -1)  # Plackett & Burman's first run
PB12_COLUMNS = 11
SIGNIFICANCE_LEVELS = (0.05, 0.01)
CODED_SUFFIX = "_coded"
TERM_LETTERS = "ABCDEFGHJKLMNPQRSTUVWXYZ"  # Design-Expert skips I and O


def _coded(name: str) -> str:
    return f"{name}{CODED_SUFFIX}"


# -- Plackett-Burman screening ----------------------------------------------------------------


def plackett_burman(factors: Mapping[str, tuple[float, float]], runs: int = 12) -> pd.DataFrame:
    """The 12-run Plackett-Burman design for up to 11 two-level factors.

    ``factors`` maps a name to its (low, high) natural levels. Columns: each factor in natural
    units, each factor coded (``<name>_coded``), and the unused generator columns as dummies
    (``dummy1_coded`` …) whose effects estimate the error. ``attrs``: ``factors``, ``dummies``.
    Rows are the 11 cyclic shifts of the generator, then the all-minus row.
    """
    if runs != 12:
        raise PotatodemError(f"only the 12-run Plackett-Burman design is built, not {runs}")
    if not 1 <= len(factors) <= PB12_COLUMNS:
        raise PotatodemError(f"a 12-run Plackett-Burman takes 1 to 11 factors, not {len(factors)}")
    coded = _pb12_matrix()
    n_columns = coded.shape[1]
    names = list(factors)
    dummies = [f"dummy{k + 1}" for k in range(n_columns - len(names))]
    table = {}
    for j, name in enumerate(names):
        low, high = factors[name]
        table[name] = np.where(coded[:, j] > 0, float(high), float(low))
    for j, name in enumerate(names + dummies):
        table[_coded(name)] = coded[:, j]
    design = pd.DataFrame(table, index=pd.RangeIndex(1, runs + 1, name="run"))
    design.attrs = {"factors": {k: tuple(map(float, v)) for k, v in factors.items()}}
    design.attrs["dummies"] = dummies
    return design


def _pb12_matrix() -> np.ndarray:
    """Plackett & Burman's 12 × 11 table, from pyDOE3's cyclic Hadamard construction."""
    import pyDOE3  # imported where a design is built: it loads much of scipy

    table = -np.rint(pyDOE3.pbdesign(PB12_COLUMNS)).astype(int)[:, ::-1]
    if tuple(table[0]) != PB12_GENERATOR:  # a pyDOE3 that builds another (equivalent) table
        raise PotatodemError("pyDOE3's 12-run Plackett-Burman is not the table this run order uses")
    return table


def _responses(design: pd.DataFrame, response, factor_names: Sequence[str]) -> np.ndarray:
    """The response per run from a column name, a sequence, or a callable of natural values."""
    if isinstance(response, str):
        if response not in design.columns:
            raise PotatodemError(f"the design has no response column '{response}'")
        values = pd.to_numeric(design[response], errors="coerce").to_numpy(dtype=float)
    elif callable(response):
        values = np.array(
            [
                float(response({n: float(row[n]) for n in factor_names}))
                for _, row in design.iterrows()
            ]
        )
    else:
        values = pd.to_numeric(pd.Series(list(response)), errors="coerce").to_numpy(dtype=float)
    if len(values) != len(design):
        raise PotatodemError(f"{len(design)} runs but {len(values)} responses")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise PotatodemError(f"run {design.index[bad[0]]}: the response is missing or not numeric")
    return values


@dataclass
class ScreeningResult:
    """Main effects of a two-level screen and their tests against the dummy columns.

    ``effects``: one row per real factor (index = factor name) with ``effect`` (mean response at
    high minus at low), ``sum_of_squares``, ``contribution_percent`` (of the total over all
    columns), ``t``, ``F``, ``p``, ``significant_05``, ``significant_01``; ``attrs["error_df"]``.
    ``model``: the ANOVA row of the real factors together. Fit statistics ``r2``, ``adj_r2``,
    ``cv_percent``, ``mean``, ``std_dev``.
    """

    effects: pd.DataFrame
    model: dict
    r2: float
    adj_r2: float
    cv_percent: float
    mean: float
    std_dev: float
    error_df: int
    factors: dict

    @property
    def significant(self) -> list[str]:
        """Factors significant at 0.05, largest |effect| first."""
        hits = self.effects[self.effects["significant_05"]]
        return list(hits["effect"].abs().sort_values(ascending=False).index)


def screen(design: pd.DataFrame, response) -> ScreeningResult:
    """Main effects of a Plackett-Burman ``design`` and their t / F tests.

    ``response``: a column of ``design``, a sequence (one value per run), or a callable of a
    dict of natural factor values. The error mean square is the mean of the dummy columns'
    sums of squares (each 1 df), as Design-Expert does when dummies are left out of the model.
    """
    factor_names = list(design.attrs["factors"])
    dummies = list(design.attrs.get("dummies", []))
    if not dummies:
        raise PotatodemError("screening needs at least one dummy column to estimate the error")
    y = _responses(design, response, factor_names)
    n = len(y)

    def column_stats(name):
        x = design[_coded(name)].to_numpy(dtype=float)
        effect = y[x > 0].mean() - y[x < 0].mean()
        return effect, n * effect**2 / 4.0

    real = {name: column_stats(name) for name in factor_names}
    dummy_ss = [column_stats(name)[1] for name in dummies]
    error_df = len(dummies)
    error_ms = float(np.sum(dummy_ss) / error_df)
    ss_total = float(np.sum((y - y.mean()) ** 2))
    if ss_total == 0:
        raise PotatodemError(f"the response is {y[0]:g} in every run: there is nothing to screen")
    effect_se = np.sqrt(4.0 * error_ms / n)
    rows = {}
    for name, (effect, ss) in real.items():
        test = f_row(ss, 1, error_ms, error_df)
        t = effect / effect_se if effect_se > 0 else np.sign(effect) * np.inf
        rows[name] = {
            "effect": effect,
            "coefficient": effect / 2.0,
            "sum_of_squares": ss,
            "contribution_percent": 100.0 * ss / ss_total if ss_total > 0 else float("nan"),
            "t": t,
            "F": test["F"],
            "p": test["p"],
        }
    effects = pd.DataFrame.from_dict(rows, orient="index")
    effects["significant_05"] = effects["p"] < SIGNIFICANCE_LEVELS[0]
    effects["significant_01"] = effects["p"] < SIGNIFICANCE_LEVELS[1]
    effects.attrs["error_df"] = error_df
    ss_model = float(effects["sum_of_squares"].sum())
    # The residual is what the real factors leave; with a saturated design it is the dummies'.
    ss_residual = ss_total - ss_model
    df_residual = n - 1 - len(factor_names)
    ms_residual = ss_residual / df_residual
    std_dev = float(np.sqrt(ms_residual))
    return ScreeningResult(
        effects=effects,
        model=f_row(ss_model, len(factor_names), ms_residual, df_residual),
        r2=ss_model / ss_total,
        adj_r2=1.0 - ms_residual / (ss_total / (n - 1)),
        cv_percent=cv_percent(std_dev, float(y.mean())),
        mean=float(y.mean()),
        std_dev=std_dev,
        error_df=error_df,
        factors=dict(design.attrs["factors"]),
    )


# -- steepest ascent --------------------------------------------------------------------------


def steepest_ascent(
    effects,
    significant: Sequence[str],
    base_point: Mapping[str, float],
    step: Mapping[str, float],
    target: float,
    base_response: float | None = None,
    n_steps: int = 6,
) -> pd.DataFrame:
    """The path from ``base_point`` (natural units) along the significant factors' effects.

    ``effects``: a ScreeningResult, its ``effects`` table, or a mapping name → effect.
    ``step``: each significant factor's step size (natural units, sign ignored); each factor
    moves by it in the direction of its effect's sign, reversed when ``base_response`` is above
    ``target`` (the path then descends). Without ``base_response`` the path ascends. Rows:
    ``step`` 0 … ``n_steps``, one column per significant factor.
    """
    if isinstance(effects, ScreeningResult):
        effects = effects.effects
    if isinstance(effects, pd.DataFrame):
        effects = effects["effect"].to_dict()
    missing = [name for name in significant if name not in step or name not in base_point]
    if missing:
        raise PotatodemError(f"no base point or step for {', '.join(missing)}")
    direction = 1.0 if base_response is None or base_response <= target else -1.0
    rows = []
    for k in range(n_steps + 1):
        row = {"step": k}
        for name in significant:
            sign = np.sign(effects[name]) * direction
            row[name] = float(base_point[name]) + k * sign * abs(float(step[name]))
        rows.append(row)
    path = pd.DataFrame(rows).set_index("step")
    path.attrs["target"] = float(target)
    return path


def bracket(path: pd.DataFrame, responses, target: float) -> dict:
    """The first pair of consecutive steps whose responses straddle ``target``.

    ``responses``: one value per path row, or a callable of a row's natural values. Returns
    ``steps`` (low, high), ``points`` (two dicts of natural values), ``responses``.
    """
    if callable(responses):
        values = np.array([float(responses(row.to_dict())) for _, row in path.iterrows()])
    else:
        values = np.asarray(responses, dtype=float)
    if len(values) != len(path):
        raise PotatodemError(f"{len(path)} path steps but {len(values)} responses")
    for k in range(len(values) - 1):
        if (values[k] - target) * (values[k + 1] - target) <= 0:
            steps = (path.index[k], path.index[k + 1])
            return {
                "steps": steps,
                "points": [path.loc[s].to_dict() for s in steps],
                "responses": (float(values[k]), float(values[k + 1])),
            }
    raise PotatodemError(
        f"the path's responses {values.min():.4g} to {values.max():.4g} do not bracket {target:g}"
    )


# -- Box-Behnken and the quadratic surface ----------------------------------------------------


def to_coded(value, low: float, centre: float, high: float):
    """Natural → coded, piecewise linear through (low, −1), (centre, 0), (high, +1)."""
    value = np.asarray(value, dtype=float)
    return np.where(
        value >= centre, (value - centre) / (high - centre), (value - centre) / (centre - low)
    )


def to_natural(coded, low: float, centre: float, high: float):
    """Coded → natural, the inverse of :func:`to_coded`."""
    coded = np.asarray(coded, dtype=float)
    return np.where(coded >= 0, centre + coded * (high - centre), centre + coded * (centre - low))


def box_behnken(
    factors: Mapping[str, tuple[float, float, float]], centre_points: int = 5
) -> pd.DataFrame:
    """The three-factor Box-Behnken design: 12 edge midpoints then ``centre_points`` centres.

    ``factors`` maps three names to (low, centre, high). Columns: natural and ``<name>_coded``;
    ``attrs["factors"]``. A centre halfway between low and high keeps the coded and actual
    quadratic equations equivalent.
    """
    names = list(factors)
    if len(names) != 3:
        raise PotatodemError(f"the Box-Behnken design here takes 3 factors, not {len(names)}")
    if centre_points < 0:
        raise PotatodemError(f"centre_points must be 0 or more, not {centre_points}")
    import pyDOE3  # imported where a design is built: it loads much of scipy

    # Pairs (A, B), (A, C), (B, C), each at (−, −), (−, +), (+, −), (+, +); then the centres.
    coded = np.rint(pyDOE3.bbdesign(3, center=centre_points)).astype(int)
    table = {}
    for j, name in enumerate(names):
        table[name] = to_natural(coded[:, j], *factors[name])
    for j, name in enumerate(names):
        table[_coded(name)] = coded[:, j]
    design = pd.DataFrame(table, index=pd.RangeIndex(1, len(coded) + 1, name="run"))
    design.attrs = {"factors": {k: tuple(map(float, v)) for k, v in factors.items()}}
    return design


def quadratic_terms(n_factors: int) -> list[tuple[str, tuple[int, ...]]]:
    """Term names and factor indices of a full quadratic: A, B, …, AB, …, A², …."""
    letters = TERM_LETTERS[:n_factors]
    terms = [(letters[i], (i,)) for i in range(n_factors)]
    terms += [
        (letters[i] + letters[j], (i, j)) for i, j in itertools.combinations(range(n_factors), 2)
    ]
    terms += [(letters[i] + "²", (i, i)) for i in range(n_factors)]
    return terms


MODELS = ("linear", "quadratic")


def dropped_terms(n_factors: int, model: str = "quadratic") -> list[str]:
    """The terms of the full quadratic that ``model`` leaves out: none for ``quadratic``, the
    interactions and squares for ``linear`` (pass as ``QuadraticRSM(drop=…)``)."""
    if model not in MODELS:
        raise PotatodemError(f"no model named '{model}' (one of {', '.join(MODELS)})")
    if model == "quadratic":
        return []
    return [name for name, idx in quadratic_terms(n_factors) if len(idx) > 1]


def _features(coded: np.ndarray, terms) -> np.ndarray:
    return np.column_stack([np.prod(coded[:, list(idx)], axis=1) for _, idx in terms])


@dataclass
class QuadraticRSM:
    """Full quadratic response surface in coded factors, fitted by least squares.

    ``factors``: name → (low, centre, high); then ``fit`` takes natural values (a DataFrame
    with those columns, or an array in that order). Without ``factors`` X is coded already.
    ``drop``: term names to leave out (e.g. ``["A²"]``), to compare reduced models.

    After ``fit``: ``terms_``, ``coef_`` (intercept first, coded units), ``cov_`` (their
    covariance), ``residual_df_``, ``anova_`` (Model, each
    term with partial sums of squares, Residual, Lack of Fit, Pure Error, Cor Total: SS, df,
    MS, F, p), ``r2_``, ``adj_r2_``, ``pred_r2_``, ``press_``, ``std_dev_``, ``mean_``,
    ``cv_percent_``, ``adeq_precision_``, ``factor_names_``.
    """

    factors: Mapping[str, tuple[float, float, float]] | None = None
    drop: Sequence[str] = ()

    def _coded_matrix(self, X) -> np.ndarray:
        if isinstance(X, pd.DataFrame):
            names = list(self.factors) if self.factors else list(X.columns)
            X = X[names].to_numpy(dtype=float)
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if self.factors:
            levels = list(self.factors.values())
            X = np.column_stack([to_coded(X[:, j], *levels[j]) for j in range(X.shape[1])])
        return X

    def fit(self, X, y) -> QuadraticRSM:
        if isinstance(X, pd.DataFrame):
            self.factor_names_ = list(self.factors) if self.factors else list(X.columns)
        else:
            width = np.atleast_2d(np.asarray(X)).shape[1]
            self.factor_names_ = list(self.factors) if self.factors else list(TERM_LETTERS[:width])
        coded = self._coded_matrix(X)
        all_terms = quadratic_terms(coded.shape[1])
        unknown = set(self.drop) - {name for name, _ in all_terms}
        if unknown:
            raise PotatodemError(f"no term named {', '.join(sorted(unknown))}")
        self.term_indices_ = [(n, idx) for n, idx in all_terms if n not in self.drop]
        self.terms_ = [n for n, _ in self.term_indices_]
        y = np.asarray(y, dtype=float)
        table, summary = term_anova(_features(coded, self.term_indices_), y, self.terms_, coded)
        self.anova_ = table
        self.coef_ = summary["coef"]
        for key in ("r2", "adj_r2", "pred_r2", "press", "std_dev", "mean", "cv_percent"):
            setattr(self, f"{key}_", summary[key])
        self.adeq_precision_ = summary["adeq_precision"]
        # the coefficients' covariance: the residual mean square times (X'X)^-1
        full = np.column_stack([np.ones(len(y)), _features(coded, self.term_indices_)])
        self.residual_df_ = len(y) - full.shape[1]
        self.cov_ = self.std_dev_**2 * np.linalg.pinv(full.T @ full)
        return self

    def predict(self, X) -> np.ndarray:
        coded = self._coded_matrix(X)
        return self.coef_[0] + _features(coded, self.term_indices_) @ self.coef_[1:]

    def predict_se(self, X) -> np.ndarray:
        """The standard error of the mean prediction at ``X``: sqrt(x' cov x), with ``cov_``
        the coefficients' covariance from the residual mean square (as Design-Expert's
        "SE Mean")."""
        coded = self._coded_matrix(X)
        full = np.column_stack([np.ones(len(coded)), _features(coded, self.term_indices_)])
        return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", full, self.cov_, full), 0.0))

    def equation(self, response: str = "y") -> str:
        """The coded equation, Design-Expert style: ``y = b0 + bA·A + … + bA²·A²``."""
        parts = [f"{self.coef_[0]:+.6g}"] + [
            f"{c:+.6g}·{name}" for name, c in zip(self.terms_, self.coef_[1:], strict=True)
        ]
        return f"{response} = " + " ".join(parts).lstrip("+")

    def actual_coefficients(self) -> dict[str, float]:
        """The same surface as a polynomial in natural units: term name → coefficient, with
        ``"intercept"`` first and factor names in place of letters (``X5·X6``, ``X5²``).

        Exact when each factor's centre is halfway between its low and high level (the coding
        is then linear); otherwise the least-squares polynomial closest over the design box.
        """
        if not self.factors:
            raise PotatodemError("actual-unit coefficients need a model with natural levels")
        levels = list(self.factors.values())
        names = self.factor_names_
        grid = np.array(list(itertools.product(*[np.linspace(lo, hi, 5) for lo, _, hi in levels])))
        features = np.column_stack([np.ones(len(grid)), _features(grid, self.term_indices_)])
        coef, *_ = np.linalg.lstsq(features, self.predict(grid), rcond=None)
        letters = dict(zip(TERM_LETTERS, names, strict=False))
        labels = ["intercept"]
        for term, idx in self.term_indices_:
            if len(idx) == 2 and idx[0] == idx[1]:
                labels.append(f"{names[idx[0]]}²")
            else:
                labels.append("·".join(letters[term[k]] for k in range(len(term))))
        return dict(zip(labels, map(float, coef), strict=True))


# -- optimisation to a target -----------------------------------------------------------------


def optimise_to_target(
    model: QuadraticRSM,
    target: float,
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> dict:
    """Natural factor values where ``model`` predicts ``target``, with ``fixed`` factors held.

    ``bounds``: natural (low, high) per free factor; default the model's factor range. With one
    free factor the solution is a point; with more, a curve or surface of solutions exists and
    the one nearest the design centre (in coded units) is returned, and ``note`` says so.
    Returns ``values`` (all factors, natural), ``predicted``, ``free``, ``note``, and with two
    free factors ``solution_curve``: a table of equivalent natural pairs on the target level.
    """
    if not model.factors:
        raise PotatodemError("optimisation needs a model fitted with natural factor levels")
    fixed = dict(fixed or {})
    names = model.factor_names_
    unknown = set(fixed) - set(names)
    if unknown:
        raise PotatodemError(f"no factor named {', '.join(sorted(unknown))}")
    free = [n for n in names if n not in fixed]
    if not free:
        raise PotatodemError("every factor is fixed: nothing to solve for")
    levels = dict(model.factors)
    bounds = {n: tuple((bounds or {}).get(n, (levels[n][0], levels[n][2]))) for n in free}
    coded_bounds = [tuple(float(to_coded(b, *levels[n])) for b in bounds[n]) for n in free]

    def natural(u):
        point = dict(fixed)
        point.update({n: float(to_natural(u[k], *levels[n])) for k, n in enumerate(free)})
        return point

    def predict(u):
        point = natural(u)
        return float(model.predict(np.array([[point[n] for n in names]]))[0])

    fixed_coded = np.array([float(to_coded(fixed[n], *levels[n])) for n in names if n in fixed])
    starts = [np.zeros(len(free))] + [
        np.array(corner) for corner in itertools.product(*coded_bounds)
    ]
    best = None
    for start in starts:
        start = np.clip(start, [b[0] for b in coded_bounds], [b[1] for b in coded_bounds])
        result = optimize.minimize(
            lambda u: float(u @ u) + float(fixed_coded @ fixed_coded),
            start,
            method="SLSQP",
            bounds=coded_bounds,
            constraints=[{"type": "eq", "fun": lambda u: predict(u) - target}],
        )
        miss = abs(predict(result.x) - target)
        if miss < 1e-6 * max(1.0, abs(target)) and (best is None or result.fun < best.fun):
            best = result
    if best is None:
        grid = np.array(list(itertools.product(*[np.linspace(*b, 21) for b in coded_bounds])))
        full = np.empty((len(grid), len(names)))
        for j, n in enumerate(names):
            full[:, j] = fixed[n] if n in fixed else to_natural(grid[:, free.index(n)], *levels[n])
        reach = model.predict(full)
        raise PotatodemError(
            f"the surface does not reach {target:g} within the bounds "
            f"(it spans about {min(reach):.4g} to {max(reach):.4g})"
        )
    curve = None
    if len(free) == 2:
        curve = _solution_curve(predict, target, coded_bounds, natural, free)
    note = (
        "a unique solution for the one free factor"
        if len(free) == 1
        else f"{len(free)} free factors and one target: solutions form a "
        f"{'curve' if len(free) == 2 else 'surface'}; this is the one nearest the design centre"
    )
    return {
        "values": natural(best.x),
        "predicted": predict(best.x),
        "free": free,
        "note": note,
        "solution_curve": curve,
    }


def _solution_curve(predict, target, coded_bounds, natural, free, n_points: int = 21):
    """Equivalent pairs: along the first free factor, the second's values on the target level.

    The surface is quadratic in each coded factor, so three evaluations give the quadratic in
    the second factor exactly and its roots inside the bounds are the solutions.
    """
    (lo1, hi1), (lo2, hi2) = coded_bounds
    rows = []
    for u1 in np.linspace(lo1, hi1, n_points):
        samples = [predict(np.array([u1, u2])) - target for u2 in (-1.0, 0.0, 1.0)]
        c2 = 0.5 * (samples[2] + samples[0]) - samples[1]
        c1 = 0.5 * (samples[2] - samples[0])
        for root in np.roots([c2, c1, samples[1]]) if abs(c2) > 1e-12 else [-samples[1] / c1]:
            if abs(np.imag(root)) < 1e-12 and lo2 - 1e-9 <= np.real(root) <= hi2 + 1e-9:
                rows.append(natural(np.array([u1, float(np.real(root))])))
    return pd.DataFrame(rows, columns=list(natural(np.zeros(2))))[free] if rows else None
