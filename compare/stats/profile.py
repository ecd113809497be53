"""Bounded weighted least squares with profile-likelihood intervals: what a fit knows.

Every fit of the suite (steady mu(I), Phi(I) of :mod:`compare.stats.fit`; the transient
inversion) goes through :func:`fit`: ``residuals(x)`` are the data minus the model in units
of their standard errors, so chi^2(x) = sum residuals^2 and the covariance is that of the
stated errors (``absolute_sigma``). For each free parameter the profile chi^2 — the minimum
of chi^2 over the other parameters with that one held — is scanned outward from the best
fit until it rises by ``delta`` (1.0: the 68.3 % interval of one parameter, Wilks).

**The one rule for "not constrained"** (used by every report of the suite): a parameter is
not constrained when its profile interval does not close inside the parameter's bounds on
either side, or when the best fit ends on a bound. Such a parameter is reported as "not
constrained", never as a number with an error bar.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, least_squares

NOT_CONSTRAINED = "not constrained"


@dataclass(frozen=True)
class Interval:
    """Profile interval of one parameter: [lo, hi] where profile chi^2 <= min + delta.

    ``lo``/``hi`` are NaN on a side where the profile does not rise by ``delta`` before the
    bound; ``at_bound``: the best fit lies on a bound.
    """

    best: float
    lo: float
    hi: float
    at_bound: bool = False

    @property
    def constrained(self) -> bool:
        return bool(np.isfinite(self.lo) and np.isfinite(self.hi) and not self.at_bound)


@dataclass
class FitResult:
    """Best fit, covariance (J^T J)^-1, correlations, profile intervals, chi^2 and dof."""

    names: tuple
    params: dict
    errors: dict  # sqrt(diag(cov)) of the free parameters; NaN where not constrained
    cov: np.ndarray
    intervals: dict
    chi2: float
    dof: int
    fixed: dict = field(default_factory=dict)

    @property
    def corr(self) -> np.ndarray:
        s = np.sqrt(np.diag(self.cov))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.cov / np.outer(s, s)

    def constrained(self, name: str) -> bool:
        return name in self.fixed or self.intervals[name].constrained

    def unconstrained(self) -> list[str]:
        return [k for k in self.intervals if not self.intervals[k].constrained]

    def formatted(self, name: str, digits: int = 4) -> str:
        """'0.2560 ± 0.0070', 'not constrained', or '0.588 (fixed)'."""
        if name in self.fixed:
            return f"{self.fixed[name]:g} (fixed)"
        if not self.constrained(name):
            return NOT_CONSTRAINED
        return f"{self.params[name]:.{digits}f} ± {self.errors[name]:.{digits}f}"


def _solve(residuals, x0, lower, upper):
    x0 = np.clip(np.asarray(x0, float), lower, upper)
    # least_squares needs a strictly interior start
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    x0 = np.clip(x0, lower + 1e-9 * span, upper - 1e-9 * span)
    return least_squares(residuals, x0, bounds=(lower, upper), method="trf", x_scale="jac",
                         xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)


def _profile_side(chi2_at, best, chi2_best, bound, step, delta, max_steps):
    """Walk from ``best`` towards ``bound`` until chi2 rises by delta; the crossing or NaN."""
    direction = np.sign(bound - best) if np.isfinite(bound) else np.sign(step)
    prev_v, prev_d = best, 0.0
    h = abs(step)
    for _ in range(max_steps):
        v = prev_v + direction * h
        if np.isfinite(bound) and (v - bound) * direction >= 0:
            v = bound
        d = chi2_at(v) - chi2_best
        if d >= delta:
            return brentq(lambda x: chi2_at(x) - chi2_best - delta, prev_v, v,
                          xtol=1e-6 * abs(v - best), rtol=1e-6)
        if v == bound:
            return float("nan")
        prev_v, prev_d = v, d
        h *= 1.6
    return float("nan")


def _covariance(J) -> np.ndarray:
    """(J^T J)^-1 (pseudo-inverse; NaN if it cannot be formed): the covariance of the
    stated errors."""
    try:
        return np.linalg.pinv(J.T @ J, rcond=1e-15)
    except np.linalg.LinAlgError:
        return np.full((J.shape[1], J.shape[1]), np.nan)


def _profile_chi2(residuals, best, i: int, others: list, lower, upper):
    """v -> the profile chi^2 of parameter ``i``: chi^2 minimised over ``others`` (from the
    best fit) with x_i = v."""
    def chi2_at(v):
        x = best.copy()
        x[i] = v
        if not others:
            return float(np.sum(residuals(x) ** 2))

        def r(xo):
            y = x.copy()
            y[others] = xo
            return residuals(y)

        s = _solve(r, best[others], lower[others], upper[others])
        return float(np.sum(s.fun ** 2))

    return chi2_at


def _profile_interval(chi2_at, best: float, chi2: float, lower: float, upper: float,
                      sd: float, at_bound: bool, delta: float, max_steps: int) -> Interval:
    """The interval where the profile chi^2 <= chi2 + delta, walked out on each side in
    steps starting at the Fisher ``sd`` (at most half the value)."""
    step = sd if np.isfinite(sd) and sd > 0 else 0.1 * max(abs(best), 1e-3)
    step = min(step, 0.5 * max(abs(best), 1e-3)) if np.isfinite(step) else step
    lo = _profile_side(chi2_at, best, chi2, lower, -step, delta, max_steps)
    hi = _profile_side(chi2_at, best, chi2, upper, step, delta, max_steps)
    return Interval(float(best), float(lo), float(hi), bool(at_bound))


def fit(residuals, x0, names, lower, upper, *, fixed: dict | None = None, delta: float = 1.0,
        max_steps: int = 40, profiles: bool = True) -> FitResult:
    """Bounded least squares of ``residuals(x_all)`` over the parameters not in ``fixed``.

    ``residuals`` takes the full vector in the order of ``names``; ``fixed`` maps names to
    held values. Returns the best fit with covariance and profile intervals (module doc);
    ``profiles=False`` (e.g. inside a bootstrap) gives best +- sqrt(cov) intervals instead.
    """
    names = tuple(names)
    fixed = dict(fixed or {})
    free = [i for i, n in enumerate(names) if n not in fixed]
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    x_all = np.asarray(x0, float).copy()
    for i, n in enumerate(names):
        if n in fixed:
            x_all[i] = fixed[n]

    def full(xf):
        x = x_all.copy()
        x[free] = xf
        return x

    lo_f, up_f = lower[free], upper[free]
    sol = _solve(lambda xf: residuals(full(xf)), x_all[free], lo_f, up_f)
    best = full(sol.x)
    chi2 = float(np.sum(sol.fun ** 2))
    cov = _covariance(sol.jac)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    tol = 1e-6 * np.where(np.isfinite(up_f - lo_f), up_f - lo_f, np.maximum(1.0, abs(sol.x)))
    at_bound = (np.abs(sol.x - lo_f) <= tol) | (np.abs(sol.x - up_f) <= tol)
    intervals = {}
    for k, i in enumerate(free):
        if profiles:
            chi2_at = _profile_chi2(residuals, best, i, [j for j in free if j != i], lower,
                                    upper)
            intervals[names[i]] = _profile_interval(chi2_at, best[i], chi2, lower[i],
                                                    upper[i], sd[k], at_bound[k], delta,
                                                    max_steps)
        else:
            intervals[names[i]] = Interval(float(best[i]), float(best[i] - sd[k]),
                                           float(best[i] + sd[k]), bool(at_bound[k]))
    params = {n: float(best[i]) for i, n in enumerate(names)}
    errors = {names[i]: float(sd[k]) if intervals[names[i]].constrained else float("nan")
              for k, i in enumerate(free)}
    return FitResult(tuple(names[i] for i in free), params, errors, cov, intervals, chi2,
                     len(sol.fun) - len(free), fixed)
