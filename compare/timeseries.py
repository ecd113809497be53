"""Means of correlated time series with honest standard errors, and drift tests.

A DEM series (``series.csv``: stresses averaged by LAMMPS over ``dem.series_interval``) is
correlated in time. The standard error of its mean is sd sqrt(tau/n), with tau the
integrated autocorrelation time in samples, tau = 1 + 2 sum_k rho(k), estimated with
Sokal's automatic window (the first M with M >= c tau(M), c = 5) by
``emcee.autocorr.integrated_time`` — a maintained implementation, not ours.

Ensembles of independent repeats give a second, assumption-free error: the scatter of the
repeat means. :func:`ensemble_mean` reports both and uses the larger (slow fluctuations
longer than a repeat's window, as in the pressure near jamming, are only seen by the
repeat scatter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOKAL_C = 5.0


def integrated_time(x) -> float:
    """Integrated autocorrelation time of ``x`` in samples (>= 1; 1 for white noise)."""
    from emcee.autocorr import integrated_time as _tau

    x = np.asarray(x, float)
    if len(x) < 4 or np.ptp(x) == 0:
        return 1.0
    return float(max(1.0, _tau(x, c=SOKAL_C, tol=0, quiet=True)[0]))


def standard_error(x) -> float:
    """Standard error of the mean of a correlated series: sd sqrt(tau/n)."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return float("nan")
    return float(np.std(x, ddof=1) * np.sqrt(integrated_time(x) / len(x)))


@dataclass(frozen=True)
class EnsembleMean:
    """Mean over repeats (equal-length series) with the within- and between-repeat errors."""

    mean: float
    se: float  # max(se_within, se_between): the one quoted
    se_within: float  # sqrt(sum of the repeats' squared autocorrelation errors)/n
    se_between: float  # std of the repeat means / sqrt(n); NaN for one repeat
    repeat_means: np.ndarray
    repeat_se: np.ndarray
    tau: np.ndarray  # integrated autocorrelation time of each repeat, in samples

    @property
    def n(self) -> int:
        return len(self.repeat_means)


def ensemble_mean(series: list) -> EnsembleMean:
    """Mean of per-repeat series and its standard error (module doc)."""
    means = np.array([np.mean(s) for s in series], float)
    ses = np.array([standard_error(s) for s in series], float)
    taus = np.array([integrated_time(s) for s in series], float)
    n = len(means)
    within = float(np.sqrt(np.nansum(ses ** 2)) / n)
    between = float(np.std(means, ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    se = max(within, between) if np.isfinite(between) else within
    return EnsembleMean(float(means.mean()), se, within, between, means, ses, taus)


def drift_p_value(series: list, split: float = 0.5) -> float:
    """p-value of 'no drift': per repeat, the mean of the last part minus the mean of the
    first (cut at ``split`` of the length); one-sample t-test of these differences over the
    independent repeats (n - 1 degrees of freedom; needs >= 3 repeats), so no autocorrelation
    model is needed. For one or two repeats: z-test with each difference's autocorrelation
    error."""
    from scipy import stats

    d, s2 = [], []
    for x in series:
        x = np.asarray(x, float)
        k = int(round(split * len(x)))
        a, b = x[:k], x[k:]
        d.append(b.mean() - a.mean())
        s2.append(standard_error(a) ** 2 + standard_error(b) ** 2)
    d = np.array(d)
    if len(d) >= 3:
        return float(stats.ttest_1samp(d, 0.0).pvalue)
    z = d.sum() / np.sqrt(np.sum(s2))
    return float(2 * stats.norm.sf(abs(z)))
