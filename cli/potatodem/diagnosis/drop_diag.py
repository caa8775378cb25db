"""Diagnosis of the drop test: locate, explain, model, select.

1. Baseline: the ``hertz`` contact with one restitution, refitted to the recordings by
   weighted least squares (the residuals are in units of the recording noise,
   :func:`potatodem.diagnosis.recordings.noise_sd`, which varies with release height).
2. Locate: residual views — each component against release height (trend, and per-height
   homogeneity: one parameter for every height), session time, landing face, specimen mass,
   and its mean level — each with a parametric-bootstrap p-value (the fitted model plus
   recording noise, refitted) and Holm's family-wise control across the views; plus the
   conservation check (no rebound faster than its impact).
3. Explain and select: each candidate of the catalogue that these recordings can test is
   refitted (its contact model's LIGGGHTS grid, or its set-up/measurement transform) and
   accepted only through the gate: BIC lower by at least :data:`GATE_BIC`, the held-out
   (highest) release heights predicted at least :data:`GATE_HELDOUT` better, its
   parameter's 95 % profile interval inside the catalogue range and excluding "off", and
   the views that triggered the search no longer significant. Effects are added one at a
   time until none passes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from potatodem.diagnosis import drop_model, recordings
from potatodem.diagnosis.catalogue import get_effect
from potatodem.diagnosis.recordings import DropObservations

GATE_BIC = 10.0
GATE_HELDOUT = 0.30
ALPHA = 0.05
CHI2_95 = stats.chi2.ppf(0.95, 1)
TIE_BIC = 2.0
# a triggering view counts as resolved when it is no longer significant, or when the
# candidate removed all but this fraction of its statistic (what remains is below the
# simulation's own precision, e.g. a 0.02 % drop-height bias from frame sampling, and is
# still shown in the views after the fit)
RESOLVED_FRACTION = 0.05
# the held-out conditions, as the statement names them
CONDITION_NAMES = {
    "release_height_mm": "release height",
    "session": "third of the session",
    "face": "face",
    "mass_ratio": "third of the mass ratios",
}

# candidate id -> (kind of change, what it changes)
EXTRA = {
    "height-datum": "datum_offset",
    "camera-scale": "scale_factor",
    "frame-rate": "time_scale_factor",
    "session-drift": "drift",
}
CONTACT = {"speed-dependent-restitution": drop_model.STIFFNESS}
CANDIDATES = tuple(CONTACT) + tuple(EXTRA)
# the components each candidate changes: its held-out gain is measured on them
AFFECTS = {
    "speed-dependent-restitution": ("ratio", "rebound"),
    "height-datum": ("ratio", "speed", "drop", "rebound"),
    "camera-scale": ("speed", "acceleration", "drop", "rebound"),
    "frame-rate": ("speed", "acceleration"),
    "session-drift": ("ratio", "rebound"),
}
# catalogue parameter holding each extra's range
CATALOGUE_PARAMETER = {
    "datum_offset": "datum_offset",
    "scale_factor": "scale_factor",
    "time_scale_factor": "time_scale_factor",
    "drift": "restitution_drift",
}
COVARIATES = (
    ("release height", "height_m", "trend"),
    ("release height", "release_height_mm", "groups"),
    ("session time", "hours", "trend"),
    ("landing face", "face", "groups"),
    ("specimen mass", "mass_g", "trend"),
)


def extra_range(name: str) -> tuple[float, float, float]:
    effect = next(e for e, p in EXTRA.items() if p == name)
    par = next(p for p in get_effect(effect).parameters if p.name == CATALOGUE_PARAMETER[name])
    return float(par.low), float(par.high), float(par.off_value)


@dataclass
class Fit:
    effects: tuple[str, ...]
    names: tuple[str, ...]
    x: np.ndarray
    chi2: float
    n: int
    pred: dict
    z: dict  # component -> standardised residuals

    @property
    def k(self) -> int:
        return len(self.x)

    @property
    def bic(self) -> float:
        return self.chi2 + self.k * math.log(self.n)

    def params(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self.x), strict=True))


@dataclass
class Problem:
    """The observations, the contact grids and the fitting machinery (the drop test;
    another test subclasses it with its own candidates, model and split)."""

    obs: DropObservations
    grids: dict  # ContactModel.id -> Grid
    rng: np.random.Generator
    bootstrap: int = 499
    _cache: dict = field(default_factory=dict)

    test = "drop"
    base_model = drop_model.BASE
    candidates = CANDIDATES
    contact = CONTACT
    extra = EXTRA
    affects = AFFECTS
    covariates = COVARIATES
    labels = drop_model.COMPONENT_LABELS
    heldout_key, heldout_unit = "rebound_mm", "mm"  # the held-out error in the user's unit

    def extra_range(self, name: str) -> tuple[float, float, float]:
        return extra_range(name)

    def describe_base(self, x) -> str:
        return self.base_model.describe(x[0])

    # ------------------------------------------------------------------ model
    def structure(self, effects) -> tuple[drop_model.Grid, tuple[str, ...]]:
        model = self.base_model
        extras = []
        for e in effects:
            if e in self.contact:
                model = self.contact[e]
            else:
                extras.append(self.extra[e])
        return self.grids[model.id], ("theta", *extras)

    def applicable(self) -> dict[str, str | None]:
        """Each candidate: None when these recordings can test it, else why not."""
        tracks = self.obs.level == "tracks"
        table = self.obs.table
        out: dict[str, str | None] = {}
        for c in CANDIDATES:
            why = None
            if c in ("camera-scale", "frame-rate") and not tracks:
                why = (
                    "needs camera tracks (tests.drop.tracks): heights alone cannot tell it "
                    "from a restitution change"
                )
            if c == "session-drift" and (not tracks or table["hours"].nunique() < 3):
                why = "needs each drop's time in the session (elapsed_min in tests.drop.trials)"
            if c in CONTACT and table["height_m"].nunique() < 3:
                why = "needs at least three release heights"
            out[c] = why
        return out

    def _data(self, data=None) -> dict:
        if data is not None:
            return data
        return {c: self.obs.table[c].to_numpy(float) for c in self.obs.components}

    def sigma(self, c: str):
        if self.obs.level == "summary":
            return self.obs.table["rebound_sigma"].to_numpy(float)
        return self.obs.sigma[c]

    def noise_profile(self) -> dict:
        """The noise sd the statistics use: per component, by release height (tracks) or
        one value (a scalar sd)."""
        out = {}
        for c, s in self.obs.sigma.items():
            if np.isscalar(s):
                out[c] = float(s)
        if len(out) == len(self.obs.sigma):
            return out
        return recordings.noise_profile(self.obs.table, self.obs.sigma)

    def predict(self, effects, x, rows=None) -> dict:
        grid, names = self.structure(effects)
        params = dict(zip(names, x, strict=True))
        table = self.obs.table if rows is None else self.obs.table.iloc[rows]
        params["hours_ref"] = float(self.obs.table["hours"].mean())
        faces = table["face"].astype(str).to_numpy() if "face" in table.columns else None
        return drop_model.predict(grid, params, table["height_m"], table["hours"], faces)

    def _whitener(self) -> np.ndarray | None:
        """Inverse Cholesky factor of the components' correlation matrix (trial level), or
        None for one component. A specimen's own restitution moves its speed ratio and its
        rebound together: whitening keeps the two from counting the same scatter twice."""
        if "whitener" not in self._cache:
            corr = getattr(self.obs, "correlation", None)
            w = None
            if corr is not None and len(self.obs.components) > 1:
                w = np.linalg.inv(np.linalg.cholesky(np.asarray(corr, float)))
            self._cache["whitener"] = w
        return self._cache["whitener"]

    def _standardised(self, effects, x, data, rows) -> tuple[dict, dict]:
        pred = self.predict(effects, x, rows)
        z = {}
        for c in self.obs.components:
            y = data[c] if rows is None else data[c][rows]
            s = self.sigma(c)
            if not np.isscalar(s) and rows is not None:
                s = s[rows]
            z[c] = (y - pred[c]) / s
        return z, pred

    def _residuals(self, effects, x, data, rows) -> tuple[np.ndarray, dict]:
        """Whitened residuals (their squares sum to chi-square) and the predictions."""
        z, pred = self._standardised(effects, x, data, rows)
        w = self._whitener()
        stacked = np.column_stack([z[c] for c in self.obs.components])
        if w is not None:
            stacked = stacked @ w.T
        return stacked.T.ravel(), pred

    def bounds(self, effects):
        grid, names = self.structure(effects)
        lo, hi = [], []
        for n in names:
            if n == "theta":
                a, b = grid.bounds
            else:
                a, b, _ = self.extra_range(n)
            lo.append(a)
            hi.append(b)
        return np.array(lo), np.array(hi)

    def start_values(self, name: str) -> tuple[float, ...]:
        """Where the fit starts an extra parameter: its "off" value (a test whose model can
        have a local minimum there starts from more values)."""
        return (self.extra_range(name)[2],)

    def fit(self, effects, data=None, rows=None, fixed: dict | None = None) -> Fit:
        """Weighted least squares of ``effects`` (on top of the baseline)."""
        effects = tuple(effects)
        data = self._data(data)
        grid, names = self.structure(effects)
        lo, hi = self.bounds(effects)
        fixed = fixed or {}
        free = [i for i, n in enumerate(names) if n not in fixed]

        def full(xf):
            x = np.empty(len(names))
            for i, n in enumerate(names):
                x[i] = fixed[n] if n in fixed else 0.0
            x[free] = xf
            return x

        def fun(xf):
            return self._residuals(effects, full(xf), data, rows)[0]

        starts = []
        extra_starts = [self.start_values(names[i]) for i in free if names[i] != "theta"]
        for theta in np.linspace(grid.bounds[0], grid.bounds[1], 4)[1:-1]:
            for combo in itertools.product(*extra_starts):
                values = iter(combo)
                x0 = [theta if names[i] == "theta" else next(values) for i in free]
                starts.append(np.clip(np.array(x0), lo[free] + 1e-9, hi[free] - 1e-9))
        best = None
        for x0 in starts:
            if not free:
                r = fun(np.array([]))
                sol = optimize.OptimizeResult(x=np.array([]), fun=r)
            else:
                sol = optimize.least_squares(
                    fun, x0, bounds=(lo[free], hi[free]), x_scale="jac", method="trf"
                )
            cost = float(np.sum(sol.fun**2))
            if best is None or cost < best[0]:
                best = (cost, sol.x)
        x = full(best[1])
        r, pred = self._residuals(effects, x, data, rows)
        zs, _ = self._standardised(effects, x, data, rows)
        return Fit(effects, names, x, float(np.sum(r**2)), len(r), pred, zs)

    # ------------------------------------------------------------------ views
    def _covariates(self) -> list[tuple[tuple[str, str], str, object]]:
        """The views' covariates as arrays: (key, kind, values or group masks)."""
        if "covariates" in self._cache:
            return self._cache["covariates"]
        table, out = self.obs.table, []
        n = len(table)
        for label, column, kind in self.covariates:
            if column not in table.columns:
                continue
            v = table[column]
            if kind == "trend":
                x = v.to_numpy(float)
                if np.unique(x).size < 3 or n < 5:
                    continue
                out.append(((label, "trend"), kind, (x - x.mean()) / (x.std() or 1.0)))
            else:
                masks = [(v == g).to_numpy() for g in v.unique()]
                masks = [m for m in masks if m.sum() >= 2]
                if len(masks) < 2:
                    continue
                out.append(((label, "groups"), kind, masks))
        self._cache["covariates"] = out
        return out

    def views(self, fit: Fit) -> dict[tuple[str, str], tuple[float, dict]]:
        """Every residual view of ``fit``: its statistic (larger: more structure), summed
        over the components as chi-square-like terms (the squared t of a trend, the
        between-group F times its degrees of freedom, n times the squared mean), and each
        component's share."""
        out: dict[tuple[str, str], tuple[float, dict]] = {}

        def add(key, comp, value):
            total, parts = out.get(key, (0.0, {}))
            parts[comp] = value
            out[key] = (total + value, parts)

        covariates = self._covariates()
        for c in self.obs.components:
            z = fit.z[c]
            n = len(z)
            if self.obs.level == "summary":
                add(("all conditions", "goodness of fit"), c, float(np.sum(z**2)))
            else:
                add(("level", "mean"), c, float(n * z.mean() ** 2))
            zc = z - z.mean()
            szz = float(zc @ zc)
            for key, kind, cov in covariates:
                if szz <= 0:
                    add(key, c, 0.0)
                    continue
                if kind == "trend":
                    r = float(cov @ zc) / math.sqrt(float(cov @ cov) * szz)
                    r2 = min(r * r, 1 - 1e-12)
                    add(key, c, r2 * (n - 2) / (1 - r2))
                else:
                    used = np.zeros(n, bool)
                    between, within, dof_w = 0.0, 0.0, 0
                    for m in cov:
                        g = z[m]
                        between += len(g) * (g.mean() - z[np.any(cov, axis=0)].mean()) ** 2
                        within += float(((g - g.mean()) ** 2).sum())
                        dof_w += len(g) - 1
                        used |= m
                    k = len(cov)
                    f = (between / (k - 1)) / (within / dof_w) if within > 0 else 0.0
                    add(key, c, f * (k - 1))
        return out

    def simulate(self, fit: Fit) -> dict:
        """Recording-noise replicate of the fitted model's predictions."""
        comps = self.obs.components
        n = len(fit.pred[comps[0]])
        noise = self.rng.standard_normal((n, len(comps)))
        w = self._whitener()
        if w is not None:  # correlated across components as the recordings are
            noise = noise @ np.linalg.inv(w).T
        return {c: fit.pred[c] + self.sigma(c) * noise[:, i] for i, c in enumerate(comps)}

    def locate(self, fit: Fit, keys=None) -> list[dict]:
        """The views of ``fit`` with bootstrap p-values and Holm-adjusted p-values."""
        observed = self.views(fit)
        if keys is not None:
            observed = {k: v for k, v in observed.items() if k in keys}
        if not observed:
            return []
        exceed = dict.fromkeys(observed, 0)
        for _ in range(self.bootstrap):
            boot = self.fit(fit.effects, data=self.simulate(fit))
            stats_b = self.views(boot)
            for k, (v, _) in observed.items():
                if stats_b.get(k, (0.0, {}))[0] >= v - 1e-12:
                    exceed[k] += 1
        rows = []
        for k, (v, parts) in observed.items():
            p = (1 + exceed[k]) / (1 + self.bootstrap)
            top = max(parts, key=parts.get)
            what = {"trend": "trend", "groups": "differences between groups"}.get(k[1], k[1])
            view = (
                f"residuals vs {k[0]} ({what})"
                if k[0] not in ("level", "all conditions")
                else f"residual {k[1]} level"
                if k[0] == "level"
                else "goodness of fit"
            )
            rows.append(
                {
                    "test": self.test,
                    "view": view,
                    "key": list(k),
                    "statistic": v,
                    "components": parts,
                    "largest": self.labels.get(top, top),
                    "p": p,
                }
            )
        rows.sort(key=lambda r: (r["p"], -r["statistic"]))
        m = len(rows)
        running = 0.0
        for i, r in enumerate(rows):
            running = max(running, min(1.0, (m - i) * r["p"]))
            r["p_holm"] = running
            r["significant"] = running < ALPHA
        return rows

    def conservation(self) -> list[dict]:
        """A passive collision cannot rebound faster than it hit."""
        if self.obs.level == "summary":
            bad = self.obs.table[self.obs.table["rebound"] > 1.0]
            if len(bad):
                return [{"test": "drop", "view": "conservation: rebound above release", "p": 0.0}]
            return []
        ratio = self.obs.table["ratio"].to_numpy(float)
        s = self.obs.sigma["ratio"]
        z = (ratio - 1.0) / s
        worst = float(z.max())
        p = float(min(1.0, len(z) * stats.norm.sf(worst)))
        if p < ALPHA:
            return [
                {
                    "test": "drop",
                    "view": "conservation: rebound faster than impact",
                    "statistic": worst,
                    "p": p,
                    "significant": True,
                }
            ]
        return []

    # ------------------------------------------------------------------ intervals
    def profile_interval(self, effects, name: str, fit: Fit) -> tuple[float | None, float | None]:
        """95 % profile-likelihood interval of one parameter (None: reaches its bound)."""
        grid, names = self.structure(effects)
        i = names.index(name)
        lo, hi = self.bounds(effects)
        best = fit.x[i]
        # the profile is measured by one procedure, fits with the parameter fixed: its
        # reference is the fixed fit at the best value (equal to the free fit, unless the
        # free fit found another local optimum of the other parameters)
        ref = self.fit(effects, fixed={name: best}).chi2

        def excess(v):
            return self.fit(effects, fixed={name: v}).chi2 - ref - CHI2_95

        def edge(limit):
            if excess(limit) < 0:
                return None
            return float(optimize.brentq(excess, min(best, limit), max(best, limit), xtol=1e-6))

        return edge(lo[i]), edge(hi[i])

    # ------------------------------------------------------------------ held out
    def split(self) -> tuple[np.ndarray, np.ndarray, list[float]]:
        heights = np.sort(self.obs.table["release_height_mm"].unique())
        n_out = max(1, len(heights) // 3)
        out_h = heights[-n_out:]
        held = self.obs.table["release_height_mm"].isin(out_h).to_numpy()
        return np.flatnonzero(~held), np.flatnonzero(held), [float(h) for h in out_h]

    # the conditions a candidate's held-out prediction is judged on: its signature's
    # covariate (``session`` is the session's thirds by time)
    heldout_groups = {
        "session-drift": "session",
        "cut-face-contact": "face",
    }
    default_group = "release_height_mm"

    def _groups(self, rows: np.ndarray, by: str) -> list[np.ndarray]:
        table = self.obs.table.iloc[rows]
        if by == "session":
            hours = table["hours"].to_numpy(float)
            edges = np.quantile(self.obs.table["hours"].to_numpy(float), [1 / 3, 2 / 3])
            key = np.digitize(hours, edges)
        else:
            key = table[by].astype(str).to_numpy()
        return [np.flatnonzero(key == k) for k in np.unique(key)]

    def heldout(self, effects, components=None, candidate: str | None = None) -> dict:
        """Fit on the training trials, predict the held-out conditions (:meth:`split`):
        the RMS over held-out conditions and ``components`` (default: all) of the mean
        standardised residual (the prediction's bias; the noise averages out), and the
        same in the user's unit (:meth:`heldout_error`)."""
        data = self._data()
        tests, preds = [], []
        for train, test in self.folds():
            f = self.fit(effects, rows=train)
            tests.append(test)
            preds.append(self._residuals(effects, f.x, data, test)[1])
        test = np.concatenate(tests)
        pred = {c: np.concatenate([p[c] for p in preds]) for c in preds[0]}
        used = [c for c in (components or self.obs.components) if c in self.obs.components]
        by = self.heldout_groups.get(candidate, self.default_group)
        groups = self._groups(test, by)
        bias = []
        for c in used:
            s = self.sigma(c)
            s = s[test] if not np.isscalar(s) else s
            z = (data[c][test] - pred[c]) / s
            bias.extend(float(z[g].mean()) for g in groups)
        bias = np.array(bias)
        return {
            "rms_bias_z": float(np.sqrt(np.mean(bias**2))),
            self.heldout_key: self.heldout_error(data, pred, test, groups),
            "components": used,
            "conditions": CONDITION_NAMES.get(by, by),
        }

    def folds(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(train, test) pairs the held-out score pools: the one :meth:`split` here (the
        highest heights are predicted from the others)."""
        train, test, _ = self.split()
        return [(train, test)]

    def interleaved_folds(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Three folds by acquisition order (every third trial held out in turn), so that
        every trial is predicted once from the other two thirds."""
        order = self.obs.table["order"].to_numpy()
        return [(np.flatnonzero(order % 3 != k), np.flatnonzero(order % 3 == k)) for k in range(3)]

    def heldout_noun(self) -> str:
        """What the held-out check predicts, as the gate's reason names it."""
        return "heights"

    def heldout_phrase(self, before: dict, after: dict) -> str:
        _, _, held = self.split()
        heights = ", ".join(f"{h:g}" for h in held)
        return (
            f"the held-out {heights} mm rebound error fell from {before['rebound_mm']:.1f} "
            f"to {after['rebound_mm']:.1f} mm"
        )

    def heldout_error(self, data, pred, test, groups) -> float:
        """The held-out error in the user's unit: RMS over the held-out conditions of the
        mean rebound height error, mm."""
        table = self.obs.table.iloc[test]
        mm = (data["rebound"][test] - pred["rebound"]) * table["release_height_mm"].to_numpy()
        return float(np.sqrt(np.mean([mm[g].mean() ** 2 for g in groups])))

    # ------------------------------------------------------------------ detectability
    def smallest_detectable(self, base: Fit, effect: str) -> float | None:
        """The smallest departure of ``effect``'s parameter from off that would lower BIC
        by :data:`GATE_BIC` in these recordings (noise-free expectation)."""
        if effect not in self.extra:
            return None
        name = self.extra[effect]
        low, high, off = self.extra_range(name)
        effects = (*base.effects, effect)
        _, names = self.structure(effects)

        def chi2(m, sign):
            x = list(base.x) + [off + sign * m]
            data = self.predict(effects, np.array(x))
            return self.fit(base.effects, data=data).chi2

        # measured from the baseline's own chi-square on its noise-free predictions (not
        # zero where the fit holds pseudo-observations, e.g. a measured amplitude table)
        floor = chi2(0.0, 1)

        def gain(m, sign):
            return chi2(m, sign) - floor - GATE_BIC - math.log(base.n)

        found = []
        for sign, limit in ((1, high - off), (-1, off - low)):
            if limit <= 1e-9 or gain(limit, sign) < 0:
                continue
            found.append(float(optimize.brentq(gain, 1e-9, limit, args=(sign,), xtol=1e-7)))
        return min(found) if found else None


class InterleavedHeldOut:
    """Held out: every third trial in acquisition order, in turn (three pooled folds), for
    a test without a condition to extrapolate to (a mixin before :class:`Problem`)."""

    def split(self):
        order = self.obs.table["order"].to_numpy()
        held = (order % 3) == 0
        return np.flatnonzero(~held), np.flatnonzero(held), ["every third trial, in turn"]

    def folds(self):
        return self.interleaved_folds()

    def heldout_noun(self) -> str:
        return "trials"


def select(problem: Problem, report=lambda line: None) -> dict:
    """Baseline, located mismatches, candidates through the gate, the accepted effects."""
    base = problem.fit(())
    located = problem.locate(base)
    conservation = problem.conservation()
    mismatches = [r for r in located if r["significant"]] + conservation
    report(
        f"baseline: {problem.describe_base(base.x)}, chi2 {base.chi2:.1f} over "
        f"{base.n} values; {len(mismatches)} significant view(s) of {len(located)}"
    )
    applicable = problem.applicable()
    accepted: list[str] = []
    current = base
    triggers = {tuple(r["key"]): r["statistic"] for r in located if r["significant"]}
    rounds = []
    ties = []
    while True:
        results = []
        for cand in problem.candidates:
            if cand in accepted:
                continue
            if applicable[cand]:
                continue
            if cand in problem.contact and any(a in problem.contact for a in accepted):
                continue
            effects = (*current.effects, cand)
            f = problem.fit(effects)
            delta = current.bic - f.bic
            before = problem.heldout(current.effects, problem.affects[cand], cand)
            after = problem.heldout(effects, problem.affects[cand], cand)
            b, a = before["rms_bias_z"], after["rms_bias_z"]
            improvement = 1.0 - a / b if b > 0 else 0.0
            _, names = problem.structure(effects)
            new = [n for n in names if n not in problem.structure(current.effects)[1]] or ["theta"]
            params = {}
            inside, excludes_off = True, True
            for n in new:
                lo_ci, hi_ci = problem.profile_interval(effects, n, f)
                value = f.params()[n]
                params[n] = {"value": value, "interval_95": [lo_ci, hi_ci]}
                if lo_ci is None or hi_ci is None:
                    inside = False
                if n in problem.extra.values():
                    off = problem.extra_range(n)[2]
                    if lo_ci is not None and hi_ci is not None and lo_ci <= off <= hi_ci:
                        excludes_off = False
            reasons, failed = [], []
            if delta < GATE_BIC:
                failed.append("bic")
                reasons.append(f"BIC fell by {delta:.1f} (< {GATE_BIC:g})")
            if improvement < GATE_HELDOUT:
                failed.append("heldout")
                reasons.append(
                    f"held-out {problem.heldout_noun()} predicted {improvement:.0%} better "
                    f"(< {GATE_HELDOUT:.0%})"
                )
            if not inside:
                failed.append("interval")
                reasons.append("its parameter's 95 % interval reaches the end of its range")
            if not excludes_off:
                failed.append("off")
                reasons.append("its parameter's 95 % interval includes 'off'")
            if not reasons:
                after_views = problem.locate(f, keys=set(triggers)) if triggers else []
                still = [
                    r
                    for r in after_views
                    if r["significant"]
                    and r["statistic"] > RESOLVED_FRACTION * triggers[tuple(r["key"])]
                ]
                if still:
                    failed.append("views")
                    reasons.append(
                        "the views that triggered the search stay significant: "
                        + "; ".join(r["view"] for r in still)
                    )
            results.append(
                {
                    "id": cand,
                    "kind": get_effect(cand).kind,
                    "parameters": params,
                    "fit": {n: float(v) for n, v in f.params().items()},
                    "delta_bic": delta,
                    "heldout_before": before,
                    "heldout_after": after,
                    "heldout_improvement": improvement,
                    "passes": not reasons,
                    "failed": failed,
                    "reason": "passes the gate" if not reasons else "; ".join(reasons),
                    "_fit": f,
                }
            )
        results.sort(key=lambda r: -r["delta_bic"])
        rounds.append(results)
        passing = [r for r in results if r["passes"]]
        for r in results:
            report(
                f"  {r['id']}: dBIC {r['delta_bic']:+.1f}, held-out "
                f"{r['heldout_improvement']:+.0%}: {r['reason']}"
            )
        if not passing:
            break
        top = passing[0]
        if len(passing) > 1 and passing[0]["delta_bic"] - passing[1]["delta_bic"] < TIE_BIC:
            ties.append([passing[0]["id"], passing[1]["id"]])
        accepted.append(top["id"])
        current = top["_fit"]
        located_now = problem.locate(current, keys=None)
        triggers = {tuple(r["key"]): r["statistic"] for r in located_now if r["significant"]}
        if len(accepted) >= 3:
            break

    # one ranked list: each candidate's best showing over the rounds
    ranked: dict[str, dict] = {}
    for results in rounds:
        for r in results:
            if r["id"] not in ranked or r["id"] in accepted:
                ranked[r["id"]] = r
    candidates = sorted(ranked.values(), key=lambda r: (r["id"] not in accepted, -r["delta_bic"]))
    for r in candidates:
        r["accepted"] = r["id"] in accepted
        r.pop("_fit", None)
    final = current
    final_views = problem.locate(final) if accepted else located
    not_testable = {c: why for c, why in applicable.items() if why}
    detectable = {}
    if not accepted:
        for c in problem.extra:
            if applicable[c] is None:
                detectable[c] = problem.smallest_detectable(base, c)
    return {
        "baseline": base,
        "final": final,
        "located": located,
        "final_views": final_views,
        "mismatches": mismatches,
        "candidates": candidates,
        "accepted": accepted,
        "ties": ties,
        "not_testable": not_testable,
        "smallest_detectable": detectable,
    }
