"""Errors of correlated series and the drift test, on synthetic AR(1) data with known answers."""

import numpy as np
import pytest
from scipy.signal import lfilter

from compare.stats.timeseries import (drift_p_value, ensemble_covariance, ensemble_mean,
                                integrated_time, standard_error)

RHO = 0.9
TAU = (1 + RHO) / (1 - RHO)  # integrated autocorrelation time of AR(1), in samples


def ar1(rng, n, rho=RHO, shape=()):
    e = rng.standard_normal(shape + (n,))
    x = lfilter([1.0], [1.0, -rho], e, axis=-1)
    return x * np.sqrt(1 - rho ** 2)  # unit variance


def test_ar1_standard_errors_within_20_percent():
    rng = np.random.default_rng(1)
    n, m = 20000, 200
    xs = ar1(rng, n, shape=(m,))
    true_se = np.sqrt(TAU / n)  # sd = 1; exact to O(1/n)
    est = np.array([standard_error(x) for x in xs])
    assert abs(np.sqrt(np.mean(est ** 2)) / true_se - 1) < 0.2
    assert np.mean(np.abs(est / true_se - 1) < 0.2) >= 0.9
    # the truth is the truth: the 200 means scatter by true_se
    assert abs(np.std(xs.mean(axis=1), ddof=1) / true_se - 1) < 0.2
    taus = np.array([integrated_time(x) for x in xs[:50]])
    assert abs(np.median(taus) / TAU - 1) < 0.15
    assert integrated_time(rng.standard_normal(5000)) < 1.3  # white noise


def test_naive_error_would_fail_here():
    """The naive sd/sqrt(n) is sqrt(TAU) ~ 4.4 times too small for this series."""
    rng = np.random.default_rng(2)
    x = ar1(rng, 20000)
    assert standard_error(x) / (np.std(x) / np.sqrt(len(x))) > 3.0


def test_ensemble_mean_uses_repeat_scatter_when_larger():
    rng = np.random.default_rng(3)
    reps = [ar1(rng, 5000) + off for off in rng.normal(0, 0.2, 10)]  # slow offsets per repeat
    e = ensemble_mean(reps)
    assert e.se_between > 2 * e.se_within and e.se == e.se_between
    e2 = ensemble_mean([ar1(rng, 5000) for _ in range(10)])
    assert 0.5 < e2.se_between / e2.se_within < 2.0  # stationary: both estimate the same


def test_drift_test_size_and_power():
    rng = np.random.default_rng(4)
    n, reps, m, alpha = 2000, 10, 200, 0.05
    p_null = np.array([drift_p_value(list(ar1(rng, n, shape=(reps,)))) for _ in range(m)])
    rate = np.mean(p_null < alpha)
    assert abs(rate - alpha) <= 3 * np.sqrt(alpha * (1 - alpha) / m)
    # a linear drift whose half-difference is 1.5 SE of one repeat's half-mean
    se_half = np.sqrt(TAU / (n / 2))
    ramp = np.linspace(-1, 1, n) * 1.5 * se_half
    p_drift = np.array([drift_p_value(list(ar1(rng, n, shape=(reps,)) + ramp))
                        for _ in range(m)])
    # power against the exact one of a t-test with 9 dof: noncentrality = mean difference
    # (1.5 se_half) over its standard error (sqrt(2) se_half / sqrt(reps))
    from scipy import stats
    nc = 1.5 / (np.sqrt(2) / np.sqrt(reps))
    tc = stats.t.ppf(1 - alpha / 2, reps - 1)
    power = stats.nct.sf(tc, reps - 1, nc) + stats.nct.cdf(-tc, reps - 1, nc)
    got = np.mean(p_drift < alpha)
    assert power > 0.8 and abs(got - power) <= 3 * np.sqrt(power * (1 - power) / m)


def test_joint_covariance_of_two_correlated_series_has_the_known_answer():
    """a, b = AR(1) series sharing a fraction c of their innovations: the long-run
    covariance of their means is known (c TAU / n off the diagonal); the joint estimate
    recovers it, and its correlation stays within [-1, 1] for every ensemble, including
    nearly collinear series where three separate estimates gave |r| > 1."""
    rng = np.random.default_rng(7)
    n, R, c = 4000, 10, 0.8
    rs = []
    for k in range(40):
        e1, e2 = rng.standard_normal((2, R, n))
        cc = 0.999 if k % 2 else c
        a = lfilter([1.0], [1.0, -RHO], e1, axis=-1) * np.sqrt(1 - RHO ** 2)
        b = lfilter([1.0], [1.0, -RHO], cc * e1 + np.sqrt(1 - cc ** 2) * e2,
                    axis=-1) * np.sqrt(1 - RHO ** 2)
        j = ensemble_covariance(list(a), list(b))
        assert abs(j.correlation) <= 1 + 1e-12
        assert j.source in ("within", "between")
        if k % 2 == 0:
            rs.append(j.correlation)
            np.testing.assert_allclose(np.diag(j.cov_within), TAU / n / R, rtol=0.25)
            assert j.cov_within[0, 1] == pytest.approx(c * TAU / n / R, rel=0.3)
    assert np.mean(rs) == pytest.approx(c, abs=0.05)
