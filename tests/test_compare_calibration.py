"""Calibration of the statistical comparison on synthetic ensembles with a known answer
(issue 8, "What must hold"): 10 repeats drawn from an iCIDR solution (nz = 31, output times
0.5-5) plus Gaussian noise with a known correlated covariance (compare.synthetic).

* the truth is accepted in 1 - alpha of 200 ensembles within 3 binomial SE, and the null
  p-values are flat;
* a = Table 1 + 16 Fisher SD (a alone; Fisher matrix of the true covariance) is rejected in
  >= 90 % of 200 ensembles (the measured power curve, bench/calibration.py: ~0 at 4 SD,
  0.3-0.6 at 8, 0.86-0.96 at 12, 1.0 at 16 -- an omnibus test over 225 values needs a
  noncentrality of ~150 for 90 % power);
* the inversion's 95 % intervals (jackknife, t_9) cover the truth in 95 % +- 3 binomial SE
  of 200 ensembles -- with the *linearised* forward model mu0 + J (theta - theta_true)
  (compare.invert.LinearModel) and the noise scaled by 1e-3 so that no interval reaches a
  bound (in the linear model coverage does not depend on the scale otherwise).
"""

import numpy as np
import pytest
from scipy import stats

from compare.consistency import INCONSISTENT, consistency_test
from compare.forward import PARAMS
from compare.invert import LinearModel, invert_data
from compare.synthetic import SCATTER, Synthetic

pytestmark = pytest.mark.slow
N = 200


@pytest.fixture(scope="module")
def synth():
    s = Synthetic.build()
    return s, s.model.jacobian(s.theta)


def test_truth_accepted_at_one_minus_alpha_and_p_values_flat(synth):
    s, _ = synth
    rng = np.random.default_rng(11)
    alpha = 0.01
    res = [consistency_test(s.draw(rng) - s.mu0, alpha=alpha) for _ in range(N)]
    acc = np.mean([r.verdict != INCONSISTENT for r in res])
    assert abs(acc - (1 - alpha)) <= 3 * np.sqrt(alpha * (1 - alpha) / N)
    p = np.array([r.p_value for r in res])
    counts = np.histogram(p, bins=10, range=(0, 1))[0]
    assert stats.chisquare(counts).pvalue > 1e-3, counts


def test_power_at_16_fisher_sd(synth):
    s, J = synth
    F = s.fisher(J)
    k = PARAMS.index("a")
    th = s.theta.copy()
    th[k] += 16 / np.sqrt(F[k, k])
    mu = s.model(th).ravel()
    rng = np.random.default_rng(12)
    rej = np.mean([consistency_test(s.draw(rng, mean=mu) - s.mu0).verdict == INCONSISTENT
                   for _ in range(N)])
    assert rej >= 0.9


def test_inversion_95_percent_intervals_cover_the_truth():
    s = Synthetic.build(scatter={k: 1e-3 * v for k, v in SCATTER.items()})
    J = s.model.jacobian(s.theta)
    lm = LinearModel(PARAMS, s.theta, s.mu0, J)
    rng = np.random.default_rng(13)
    hits = np.zeros(len(PARAMS))
    for _ in range(N):
        inv = invert_data(s.data(s.draw(rng)), lm, profile=False, level=0.95)
        for k, n in enumerate(PARAMS):
            iv = inv.honest.intervals[n]
            hits[k] += iv.lo <= s.theta[k] <= iv.hi
    cov = hits / N
    band = 3 * np.sqrt(0.95 * 0.05 / N)
    assert np.all(np.abs(cov - 0.95) <= band), dict(zip(PARAMS, cov))
