"""Profile-likelihood fits (compare.stats.profile): known answers on synthetic data."""

import numpy as np
import pytest

from compare.stats.profile import fit


def _line(seed=0, n=20, sigma=0.1):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n)
    y = 1.0 + 2.0 * x + sigma * rng.standard_normal(n)
    return x, y, sigma


def test_linear_model_profile_equals_covariance():
    """For a linear model chi^2 is quadratic: the profile interval is best +- sd exactly."""
    x, y, s = _line()
    r = fit(lambda p: (y - p[0] - p[1] * x) / s, [0.0, 0.0], ("a", "b"),
            [-np.inf, -np.inf], [np.inf, np.inf])
    A = np.vstack([np.ones_like(x), x]).T / s
    cov = np.linalg.inv(A.T @ A)
    np.testing.assert_allclose(r.cov, cov, rtol=1e-6)
    for k, n in enumerate(("a", "b")):
        iv = r.intervals[n]
        assert iv.constrained
        np.testing.assert_allclose([iv.lo, iv.hi], [r.params[n] - np.sqrt(cov[k, k]),
                                                    r.params[n] + np.sqrt(cov[k, k])], rtol=1e-6)
    assert r.dof == len(x) - 2


@pytest.mark.slow
def test_coverage_of_profile_intervals():
    """Over 300 synthetic data sets the 68.3 % interval covers the truth 68.3 % +- 3 SE."""
    hits = 0
    n = 300
    for seed in range(n):
        rng = np.random.default_rng(seed)
        x = np.linspace(0.05, 0.3, 8)
        y = 0.25 + 0.3 * x / (0.15 + x) + 0.005 * rng.standard_normal(8)
        r = fit(lambda p: (y - p[0] - p[1] * x / (0.15 + x)) / 0.005, [0.2, 0.2],
                ("c", "k"), [0, 0], [1, 5])
        iv = r.intervals["k"]
        hits += iv.lo <= 0.3 <= iv.hi
    p = 0.6827
    assert abs(hits / n - p) <= 3 * np.sqrt(p * (1 - p) / n)


def test_saturation_scale_not_constrained_on_a_line():
    """(2.10) fitted to points on a straight line: mu_d and I0 run off together, and the rule
    says so (the profile does not close inside the bounds)."""
    I = np.linspace(0.05, 0.19, 6)
    mu = 0.30 + 0.5 * I
    r = fit(lambda p: (mu - p[0] - (p[1] - p[0]) / (p[2] / I + 1)) / 0.003,
            [0.25, 0.6, 0.15], ("mu_s", "mu_d", "I0"), [0, 0, 1e-4], [2, 50, 100])
    assert not r.constrained("mu_d") and not r.constrained("I0")
    assert r.formatted("mu_d") == "not constrained"
    assert r.constrained("mu_s")
    # with mu_d held, I0 is constrained
    r2 = fit(lambda p: (mu - p[0] - (p[1] - p[0]) / (p[2] / I + 1)) / 0.003,
             [0.25, 0.6, 0.15], ("mu_s", "mu_d", "I0"), [0, 0, 1e-4], [2, 50, 100],
             fixed={"mu_d": 0.9})
    assert r2.constrained("I0") and r2.formatted("mu_d") == "0.9 (fixed)"


def test_best_fit_on_a_bound_is_not_constrained():
    x, y, s = _line()
    r = fit(lambda p: (y - p[0] - p[1] * x) / s, [0.5, 0.5], ("a", "b"), [0, 0], [0.5, 10])
    assert r.intervals["a"].at_bound and not r.constrained("a")
