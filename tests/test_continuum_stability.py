"""Numerical linear stability (appendix A) from the model's own flux functions."""

import numpy as np
import pytest

from continuum.rheology import ICIDR, Material, MuIPhiI, chi
from continuum.stability import growth_rate, lambda_plus_mu_i, leading_coefficient, stability_table
from icidr.case import load_case

MAT = Material()


@pytest.mark.parametrize("kind", ["gaussian_w", "sine"])
def test_mu_i_ill_posed_exactly_where_chi_positive(kind):
    tab = stability_table(load_case(None, [f"initial.kind={kind}", "continuum.nz=101"]))
    ill = tab["chi"] > 0
    assert ill.any() and not ill.all()
    Lm = tab["Lambda_muI"]
    assert np.all(Lm[ill] > 1e-3) and np.all(np.abs(Lm[~ill]) < 1e-6)
    # Re lambda ~ Lambda xi^2: quadrupling xi multiplies the growth by ~16 where chi > 0
    g = tab["growth_muI"][ill]
    assert np.allclose(g[:, -1] / g[:, -9], (tab["xi"][-1] / tab["xi"][-9]) ** 2, rtol=1e-3)


@pytest.mark.parametrize("kind", ["gaussian_w", "sine"])
def test_icidr_growth_bounded_at_the_same_states(kind):
    tab = stability_table(load_case(None, [f"initial.kind={kind}", "continuum.nz=101"]))
    g = tab["growth_icidr"]
    assert np.all(tab["Lambda_icidr"] < 1e-6)
    assert np.all(np.abs(g[:, -1] - g[:, -5]) < 1e-3 * (1 + np.abs(g[:, -5])))  # saturates


def test_numerical_lambda_equals_closed_form_a9():
    rng = np.random.default_rng(0)
    phi = rng.uniform(0.7, 0.81, 200)
    uz = rng.uniform(-1, 1, 200)
    wz = rng.uniform(-1, 1, 200)
    num = leading_coefficient(MuIPhiI(MAT), phi, uz, wz, xi_large=1e5)
    ana = lambda_plus_mu_i(MAT, phi, uz, wz)
    pos = ana > 0
    assert np.allclose(num[pos], ana[pos], rtol=1e-6)
    assert np.all(np.abs(num[~pos]) < 1e-6 * np.abs(ana[~pos]).max())
    # (A 16)-(A 18): Lambda_+ > 0 <=> chi > 0
    assert np.array_equal(pos, chi(MAT, phi, uz, wz) > 0)
