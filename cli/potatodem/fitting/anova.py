"""Least-squares ANOVA building blocks, as Design-Expert prints them.

Plain numpy + scipy rather than statsmodels: every quantity here (partial sums of squares, lack
of fit against replicated points, PRESS, adequate precision) is a few lines of linear algebra,
statsmodels has no lack-of-fit or adequate-precision table, and one fewer dependency keeps the
CLI install light. The tests check the numbers against closed forms, and (tests/test_doe_analyze.py)
against statsmodels' OLS, Type III ANOVA and influence measures on textbook data sets.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from potatodem.errors import PotatodemError

ANOVA_COLUMNS = ["sum_of_squares", "df", "mean_square", "F", "p"]


def least_squares(features: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Coefficients and residual sum of squares of ``y ~ features`` (no intercept added)."""
    coef, *_ = np.linalg.lstsq(features, y, rcond=None)
    residual = y - features @ coef
    return coef, float(residual @ residual)


def f_row(sum_of_squares: float, df: int, error_mean_square: float, error_df: int) -> dict:
    """One ANOVA row: SS, df, MS and the F test of MS against the error mean square."""
    mean_square = sum_of_squares / df if df > 0 else float("nan")
    if df > 0 and error_df > 0 and error_mean_square > 0:
        f = mean_square / error_mean_square
        p = float(stats.f.sf(f, df, error_df))
    elif df > 0 and error_df > 0 and mean_square > 0:
        f, p = float("inf"), 0.0  # exact data: any real effect is infinitely significant
    else:
        f, p = float("nan"), float("nan")
    return {"sum_of_squares": sum_of_squares, "df": df, "mean_square": mean_square, "F": f, "p": p}


def cv_percent(std_dev: float, mean: float) -> float:
    """Coefficient of variation, % of the mean (NaN for a zero mean)."""
    return 100.0 * std_dev / abs(mean) if mean != 0 else float("nan")


def pure_error(points: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    """Sum of squares and df of the scatter among runs at identical design points."""
    _, group = np.unique(np.round(points, 12), axis=0, return_inverse=True)
    group = np.ravel(group)
    ss = 0.0
    for g in np.unique(group):
        members = y[group == g]
        ss += float(np.sum((members - members.mean()) ** 2))
    return ss, int(len(y) - len(np.unique(group)))


def aliased_terms(full: np.ndarray, names: list[str]) -> list[str]:
    """Names of the columns of ``full`` that are linear combinations of the columns before them
    (e.g. ``A²`` when A has only two levels: it is then the intercept column)."""
    scale = np.linalg.norm(full, axis=0)
    scaled = full / np.where(scale > 0, scale, 1.0)
    aliased, kept = [], []
    for k, name in enumerate(names):
        trial = scaled[:, [*kept, k]]
        if scale[k] == 0 or np.linalg.matrix_rank(trial) <= len(kept):
            aliased.append(name)
        else:
            kept.append(k)
    return aliased


def term_anova(
    features: np.ndarray, y: np.ndarray, term_names: list[str], points: np.ndarray
) -> tuple[pd.DataFrame, dict]:
    """ANOVA of ``y ~ 1 + features``: Model, each term (partial, Type III sum of squares, as
    Design-Expert's default), Residual, Lack of Fit, Pure Error, Cor Total.

    ``points`` are the design coordinates used to find replicates for pure error. Returns the
    table (index = source) and the coefficients, residuals and fit statistics.
    """
    y = np.asarray(y, dtype=float)
    n, n_terms = features.shape
    if np.any(~np.isfinite(y)):
        raise PotatodemError("the response has a missing or non-numeric value")
    if n <= n_terms + 1:
        raise PotatodemError(f"{n_terms} terms and an intercept need more than {n_terms + 1} runs")
    full = np.column_stack([np.ones(n), features])
    aliased = aliased_terms(full, ["intercept", *term_names])
    if aliased:
        raise PotatodemError(
            f"the design cannot estimate {', '.join(aliased)}: aliased with the terms before "
            f"{'it' if len(aliased) == 1 else 'them'}"
        )
    coef, ss_residual = least_squares(full, y)
    ss_total = float(np.sum((y - y.mean()) ** 2))
    if ss_total == 0:
        raise PotatodemError(f"the response is {y[0]:g} in every run: there is nothing to fit")
    df_residual = n - n_terms - 1
    ms_residual = ss_residual / df_residual

    rows = {"Model": f_row(ss_total - ss_residual, n_terms, ms_residual, df_residual)}
    for k, name in enumerate(term_names):
        reduced = np.delete(full, k + 1, axis=1)
        _, ss_without = least_squares(reduced, y)
        rows[name] = f_row(ss_without - ss_residual, 1, ms_residual, df_residual)
    rows["Residual"] = f_row(ss_residual, df_residual, float("nan"), 0)
    ss_pe, df_pe = pure_error(points, y)
    df_lof = df_residual - df_pe
    if df_pe > 0 and df_lof > 0:
        rows["Lack of Fit"] = f_row(ss_residual - ss_pe, df_lof, ss_pe / df_pe, df_pe)
        rows["Pure Error"] = f_row(ss_pe, df_pe, float("nan"), 0)
    rows["Cor Total"] = f_row(ss_total, n - 1, float("nan"), 0)
    table = pd.DataFrame.from_dict(rows, orient="index")[ANOVA_COLUMNS]
    table["df"] = table["df"].astype(int)
    table.loc["Cor Total", "mean_square"] = float("nan")  # Design-Expert leaves it blank

    fitted = full @ coef
    leverage = np.einsum("ij,ji->i", full, np.linalg.pinv(full))
    # A run with leverage 1 is fitted exactly whatever its value: PRESS is undefined (N/A).
    press = (
        float(np.sum(((y - fitted) / (1.0 - leverage)) ** 2))
        if np.all(1.0 - leverage > 1e-9)
        else float("nan")
    )
    std_dev = float(np.sqrt(ms_residual))
    n_params = n_terms + 1
    # Design-Expert: signal (range of predictions) over the mean prediction standard error.
    mean_prediction_variance = n_params * ms_residual / n
    summary = {
        "coef": coef,
        "fitted": fitted,
        "std_dev": std_dev,
        "mean": float(y.mean()),
        "cv_percent": cv_percent(std_dev, float(y.mean())),
        "r2": 1.0 - ss_residual / ss_total,
        "adj_r2": 1.0 - ms_residual / (ss_total / (n - 1)),
        "pred_r2": 1.0 - press / ss_total,
        "press": press,
        "adeq_precision": (
            float((fitted.max() - fitted.min()) / np.sqrt(mean_prediction_variance))
            if mean_prediction_variance > 0
            else float("inf")
        ),
    }
    return table, summary
