"""Fit of (2.10) and (2.11): recovers known parameters; uncertainties cover the truth."""

import numpy as np
import pytest

from compare.fit import (PAPER_TABLE_1, SteadyPoint, block_samples, fit_points, mu_of_I,
                         table_1_markdown)

TRUE = PAPER_TABLE_1


def synthetic_points(rng, phi0s, rel_noise=0.02, sI_rel=0.01):
    pts = []
    for phi0 in phi0s:
        I_true = (TRUE["phi_c"] - phi0) / TRUE["a"]
        mu_true = mu_of_I(I_true, TRUE["mu_s"], TRUE["mu_d"], TRUE["I0"])
        sI, smu = sI_rel * I_true, rel_noise * mu_true
        pts.append(SteadyPoint(phi0, I_true + sI * rng.normal(), mu_true + smu * rng.normal(),
                               phi0, 1.0, 1 / 30, sI, smu, 0.0, 10))
    return pts


def test_fit_recovers_known_parameters_with_noise():
    rng = np.random.default_rng(4)
    phi0s = np.linspace(0.60, 0.80, 11)  # I from 0.05 to 0.7: both branches of (2.10)
    fit = fit_points(synthetic_points(rng, phi0s))
    for k, v in TRUE.items():
        assert abs(fit.params[k] - v) < 3 * fit.errors[k], (k, fit.params[k], fit.errors[k])
        assert fit.errors[k] < 0.2 * abs(v)
    assert "mu_s" in table_1_markdown(fit)


def test_uncertainties_cover_the_truth_at_the_stated_rate():
    # over many synthetic data sets, |fit - truth| < 1 sigma about 68 % of the time
    rng = np.random.default_rng(5)
    phi0s = np.linspace(0.60, 0.80, 11)
    hits = {k: 0 for k in TRUE}
    n = 150
    for _ in range(n):
        fit = fit_points(synthetic_points(rng, phi0s))
        for k in TRUE:
            hits[k] += abs(fit.params[k] - TRUE[k]) < fit.errors[k]
    for k, h in hits.items():
        assert 0.55 < h / n < 0.82, (k, h / n)


def test_block_samples_measure_mu_and_I_from_stress_and_shear_rate():
    from compare.coarse_grain import Profiles
    nf, nb, H = 20, 15, 30.0
    z = (np.arange(nb) + 0.5) * 2.0
    p, tau, g = 0.09, 0.03, 1 / 30
    sigma = np.zeros((nf, nb, 3))
    sigma[..., 0] = sigma[..., 1] = -p
    sigma[..., 2] = tau
    u = np.broadcast_to(g * z, (nf, nb)).copy()
    prof = Profiles(z, np.arange(nf) * 1.0, np.full((nf, nb), 0.78), np.full((nf, nb), 0.78),
                    u, np.zeros((nf, nb)), sigma, sigma, 0 * sigma, "area", 2.0, H)
    s = block_samples(prof, 4, d=1.0, rho=1.0)
    np.testing.assert_allclose(s["mu"], tau / p)
    np.testing.assert_allclose(s["I"], g / np.sqrt(p))
    np.testing.assert_allclose(s["phi"], 0.78)
    assert len(s["I"]) == 4


def test_steady_point_error_is_the_larger_of_block_and_repeat_scatter():
    from compare.coarse_grain import Profiles
    from compare.fit import steady_point

    def prof(p):
        nf, nb = 10, 5
        z = (np.arange(nb) + 0.5) * 2.0
        sig = np.zeros((nf, nb, 3))
        sig[..., 0] = sig[..., 1] = -p
        sig[..., 2] = 0.4 * p
        u = np.broadcast_to(z / 10.0, (nf, nb)).copy()
        return Profiles(z, np.arange(nf) * 1.0, np.full((nf, nb), 0.78), 0 * u, u,
                        0 * u, sig, sig, 0 * sig, "area", 2.0, 10.0)

    # each repeat is constant in time (block scatter 0), the repeats differ: I scatters
    pt = steady_point(0.78, [prof(0.08), prof(0.10)], n_blocks=5, d=1.0, rho=1.0)
    I = [0.1 / np.sqrt(0.08), 0.1 / np.sqrt(0.10)]
    assert pt.I == pytest.approx(np.mean(I))
    assert pt.sI == pytest.approx(np.std(I, ddof=1) / np.sqrt(2), rel=1e-9)
    assert pt.mu == pytest.approx(0.4) and pt.smu == pytest.approx(0.0, abs=1e-12)
