"""Numerical linear stability (appendix A) from the model's own flux functions."""

import numpy as np
import pytest

from continuum.rheology import Material, MuIPhiI, chi
from continuum.stability import lambda_plus_mu_i, leading_coefficient, stability_table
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


@pytest.mark.parametrize("rheology", ["muI", "icidr"])
def test_steady_state_is_linearly_stable_and_slow_phi_modes_match_quasi_static_rate(rheology):
    """Eigenvalues of the discrete Jacobian at (3.10) (Chebyshev): none grows; for iCIDR the
    slow phi modes accumulate at the quasi-static rate -0.0274 (inertia slows only the
    lowest ones, down to -0.0025): the phi profile of (5.7) relaxes on a ~100 time scale."""
    from continuum.model import ShearCellModel
    from continuum.rheology import RHEOLOGIES
    from continuum.stability import quasi_static_rate
    from icidr.initial import InitialField

    c = load_case(None, ["initial.kind=steady", "continuum.scheme=chebyshev", "continuum.nz=41",
                         f"continuum.rheology={rheology}"])
    m = ShearCellModel.from_case(c)
    ev = np.sort(np.linalg.eigvals(m.jacobian(0.0, m.initial_state(InitialField.from_case(c))))
                 .real)[::-1]
    assert ev[0] < 1e-10
    if rheology == "muI":   # its phi modes relax as fast as momentum diffuses: no separation
        return
    lam = quasi_static_rate(RHEOLOGIES[rheology](MAT), 0.78, 1 / 30)
    assert lam < 0
    slow = ev[(ev < -1e-8) & (ev > 1.5 * lam)]
    assert slow.min() == pytest.approx(lam, rel=0.02) and np.all(slow >= lam * 1.001)


def test_fd_smooth_slow_modes_match_chebyshev():
    """The slowest smooth phi modes about (3.10) are the same for both discretisations.
    (FD also has weakly damped odd-even phi modes, decay -> 0 like h^2: face averaging of
    phi does not see a checkerboard; they are not excited by smooth data.)"""
    from continuum.model import ShearCellModel
    from icidr.initial import InitialField

    rates = {}
    for scheme, nz in (("fd", 101), ("chebyshev", 41)):
        c = load_case(None, ["initial.kind=steady", f"continuum.scheme={scheme}",
                             f"continuum.nz={nz}"])
        m = ShearCellModel.from_case(c)
        J = m.jacobian(0.0, m.initial_state(InitialField.from_case(c)))
        ev, V = np.linalg.eig(J.toarray() if hasattr(J, "toarray") else J)
        phi = V[:m.n].real
        changes = (np.abs(np.diff(np.sign(phi), axis=0)) > 0).sum(axis=0)
        keep = (changes >= 1) & (changes <= 3) & (ev.real < -1e-4)
        rates[scheme] = np.sort(ev.real[keep])[::-1][:3]
    assert np.allclose(rates["fd"], rates["chebyshev"], rtol=0.01)
