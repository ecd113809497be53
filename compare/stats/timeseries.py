"""Means of correlated time series with honest standard errors, and drift tests.

A DEM series (``series.csv``: stresses averaged by LAMMPS over ``dem.series_interval``) is
correlated in time. The standard error of its mean is sd sqrt(tau/n), with tau the
integrated autocorrelation time in samples, tau = 1 + 2 sum_k rho(k), estimated with
Sokal's automatic window (the first M with M >= c tau(M), c = 5) by
``emcee.autocorr.integrated_time`` — a maintained implementation, not ours.

Ensembles of independent repeats give a second, assumption-free error: the scatter of the
repeat means. :func:`ensemble_mean` reports both and uses the larger (slow fluctuations
longer than a repeat's window, as in the pressure near jamming, are only seen by the
repeat scatter). Two series measured together (mu and I of a steady point) get one joint
2 x 2 covariance of their means (:func:`ensemble_covariance`), never a mix of estimators.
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


def sokal_window(x) -> int:
    """Sokal's window M ~ c tau of ``x`` (samples): the lags the autocorrelation sum keeps."""
    return int(np.ceil(SOKAL_C * integrated_time(x)))


def long_run_covariance(X: np.ndarray, window: int) -> np.ndarray:
    """Covariance of the column means of ``X`` (n, k), one correlated series per column:
    (Gamma_0 + sum_{l=1}^{M} (Gamma_l + Gamma_l^T))/n with the same window M for every
    pair (so the diagonal is the autocorrelation error at window M), projected on the
    positive semi-definite matrices (negative eigenvalues set to 0), so |r| <= 1."""
    X = np.asarray(X, float)
    n = len(X)
    Xc = X - X.mean(axis=0)
    G = Xc.T @ Xc / n
    for lag in range(1, min(int(window), n - 1) + 1):
        g = Xc[lag:].T @ Xc[:-lag] / n
        G += g + g.T
    w, V = np.linalg.eigh(G / n)
    return (V * np.clip(w, 0.0, None)) @ V.T


@dataclass(frozen=True)
class EnsembleCovariance:
    """Joint mean of k quantities over repeats and one covariance of it (k x k)."""

    mean: np.ndarray
    cov: np.ndarray          # the one quoted: cov_within or cov_between, whole
    cov_within: np.ndarray   # sum of the repeats' long-run covariances / n^2
    cov_between: np.ndarray  # sample covariance of the repeat means / n; NaN for one repeat
    source: str              # "within" | "between"

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def correlation(self) -> float:
        """r of the first two quantities (0 when either has no variance)."""
        d = self.se[0] * self.se[1]
        return float(self.cov[0, 1] / d) if d > 0 else 0.0


def ensemble_covariance(*series: list) -> EnsembleCovariance:
    """Means of k quantities, each given as per-repeat series (equal length per repeat),
    with one joint covariance of the means: the within-repeat long-run covariance (one
    Sokal window per repeat, the widest of its k series) or the between-repeat covariance
    of the repeat means, whichever is larger on average over the quantities' variances
    (the larger says fluctuations slower than the window exist); each is positive
    semi-definite, so the quoted correlation is within [-1, 1]."""
    per = [np.column_stack(rows) for rows in zip(*series)]   # per repeat: (n_t, k)
    n = len(per)
    means = np.array([x.mean(axis=0) for x in per])
    within = sum(long_run_covariance(x, max(sokal_window(c) for c in x.T)) for x in per) / n**2
    k = means.shape[1]
    if n < 2:
        return EnsembleCovariance(means.mean(axis=0), within, within,
                                  np.full((k, k), np.nan), "within")
    between = np.atleast_2d(np.cov(means.T, ddof=1)) / n
    dw = np.diag(within)
    ratio = np.mean(np.where(dw > 0, np.diag(between) / np.where(dw > 0, dw, 1.0), np.inf))
    use_between = ratio > 1.0
    return EnsembleCovariance(means.mean(axis=0), between if use_between else within, within,
                              between, "between" if use_between else "within")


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
