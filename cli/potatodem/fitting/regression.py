"""Polynomial response fits and their inversion at a measured value."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from potatodem.errors import PotatodemError


@dataclass
class PolynomialFit:
    """Least-squares polynomial ``y = sum_k coef_[k] x^k`` (scikit-learn style: fit, predict).

    After ``fit``: ``coef_`` (ascending powers), ``r2_``, ``rmse_``, ``x_range_``.
    """

    degree: int = 2

    def fit(self, x, y) -> PolynomialFit:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if len(x) < self.degree + 1:
            raise PotatodemError(
                f"a degree-{self.degree} fit needs at least {self.degree + 1} points, got {len(x)}"
            )
        self.coef_ = np.polynomial.polynomial.polyfit(x, y, self.degree)
        residual = y - self.predict(x)
        total = np.sum((y - y.mean()) ** 2)
        self.r2_ = float(1.0 - np.sum(residual**2) / total) if total > 0 else float("nan")
        self.rmse_ = float(np.sqrt(np.mean(residual**2)))
        self.x_range_ = (float(x.min()), float(x.max()))
        return self

    def predict(self, x):
        return np.polynomial.polynomial.polyval(np.asarray(x, dtype=float), self.coef_)

    def invert(
        self, y_target: float, x_range: tuple[float, float] | None = None, margin: float = 0.5
    ) -> float | None:
        """The x in ``x_range`` (default: the fitted range widened by ``margin`` of its
        width on each side) where the fit equals ``y_target``; None when there is none.

        Among several roots the one nearest the fitted range's centre is returned.
        """
        lo, hi = x_range or self.x_range_
        if x_range is None:
            width = hi - lo
            lo, hi = lo - margin * width, hi + margin * width
        shifted = self.coef_.copy()
        shifted[0] -= y_target
        roots = np.polynomial.polynomial.polyroots(shifted)
        real = [r.real for r in roots if abs(r.imag) < 1e-9 and lo <= r.real <= hi]
        if not real:
            return None
        centre = 0.5 * sum(self.x_range_)
        return float(min(real, key=lambda r: abs(r - centre)))

    def equation(self, x_name: str = "x", y_name: str = "y") -> str:
        terms = []
        for power, c in enumerate(self.coef_):
            var = "" if power == 0 else (x_name if power == 1 else f"{x_name}^{power}")
            terms.append(f"{c:+.4g}{'·' + var if var else ''}")
        return f"{y_name} = " + " ".join(terms).lstrip("+")

    def to_dict(self) -> dict:
        return {
            "degree": self.degree,
            "coefficients_ascending": list(map(float, self.coef_)),
            "r2": self.r2_,
            "rmse": self.rmse_,
            "x_range": list(self.x_range_),
        }
