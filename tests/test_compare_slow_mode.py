"""The slow-mode rate fit recovers a known synthetic decay within its error."""

import numpy as np
import pytest
from scipy.signal import lfilter

from compare.stats.slow_mode import amplitudes, fit_rate, mode_shape


def synthetic(rng, lam=-0.027, A=0.02, R=10, noise=0.003):
    t = np.arange(20.0, 151.0, 10.0)
    nb = 15
    z = (np.arange(nb) + 0.5) / nb
    shape = np.sin(2 * np.pi * z)
    # per repeat: the decaying mode + noise correlated in time (AR(1) between output times)
    e = lfilter([1.0], [1.0, -0.6], rng.standard_normal((R, nb, len(t))), axis=-1) * 0.8
    phi = 0.78 + A * np.exp(lam * (t - 20.0))[None, :, None] * shape[None, None, :] \
        / np.linalg.norm(shape) + noise * np.swapaxes(e, 1, 2)
    return t, phi, shape


def test_known_decay_is_recovered_within_its_error():
    t, phi, shape = synthetic(np.random.default_rng(100))
    r = fit_rate(t, amplitudes(phi, 0.78, mode_shape(shape + 0.78, 0.78)), 20.0, n_boot=200)
    assert abs(r.rate + 0.027) < 3 * r.se and r.se < 0.01
    assert 0.5 < r.se_bootstrap / r.se_fit < 3  # both see the same noise (AR(1) in time)


@pytest.mark.slow
def test_known_decay_is_recovered_within_its_bootstrap_error_in_most_trials():
    hits, n = 0, 40
    for seed in range(n):
        rng = np.random.default_rng(seed)
        t, phi, shape = synthetic(rng)
        e = mode_shape(shape + 0.78, 0.78)
        r = fit_rate(t, amplitudes(phi, 0.78, e), 20.0, n_boot=100, seed=seed)
        assert r.se > 0 and r.rate < 0
        hits += abs(r.rate + 0.027) < 2 * r.se
    assert hits / n >= 0.8  # a 2-sigma interval: ~95 % nominal, 80 % allows the bootstrap's
                            # own noise with 10 repeats and 40 trials


def test_noiseless_iCIDR_like_series_gives_its_exact_rate():
    t = np.linspace(20, 150, 14)
    a = 0.019 * np.exp(-0.0123 * (t - 20))
    r = fit_rate(t, a, 20.0)
    assert abs(r.rate + 0.0123) < 1e-6 and abs(r.A - 0.019) < 1e-8
