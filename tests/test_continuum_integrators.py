"""The two integrators (``continuum.integrator``, issue 9): blow-up semantics and the t*
sweep agree between CVODE and scipy's BDF (profiles of figs 3, 6, 7: test_continuum_solver)."""

from types import SimpleNamespace

import numpy as np
import pytest

from continuum import solve
from continuum.integrators import STEPPERS, cvode_available
from continuum.model import ShearCellModel
from continuum.rates import domain_margins
from icidr.case import load_case

needs_cvode = pytest.mark.skipif(not cvode_available(), reason="scikit-sundae not installed")


def both(name, *overrides):
    case = load_case(name, list(overrides))
    return solve(case, integrator="cvode"), solve(case, integrator="scipy")


@pytest.mark.slow
@needs_cvode
def test_sweep_t_star_falls_with_nz_and_agrees_within_2_percent():
    """Fig. 4b sweep (Chebyshev mu(I),Phi(I), Nz = 31..301): every Nz >= 81 blows up, t*
    decreases with Nz on the CVODE backend and each t* (t_end = 0.5 for the coarse grids
    that finish) is within 2 % of the scipy backend's (measured: <= 0.3 %, at Nz = 301)."""
    case = load_case("inputs/fig4b_sweep.toml")
    rows = []
    for nz in case.continuum.nz_list:
        a, b = both("inputs/fig4b_sweep.toml", f"continuum.nz={nz}")
        assert a.status == b.status, nz
        assert abs(a.t_end - b.t_end) <= 0.02 * b.t_end, (nz, a.t_end, b.t_end)
        rows.append((nz, a.status, a.t_end))
    blew = [t for nz, st, t in rows if st == "blew_up"]
    assert all(st == "blew_up" for nz, st, _ in rows if nz >= 81)      # fig. 4b
    assert all(x > y for x, y in zip(blew, blew[1:]))


class _Drift:
    """Three nodes of phi moving at the constant rate ``rate``: phi = 0.5 + rate t leaves
    (0, phi_c = 0.8) at a known time. Just the interface the integrators use."""

    n = size = 3
    unknown = np.arange(3)
    grid = SimpleNamespace(dense=True)
    rheo = SimpleNamespace(mat=SimpleNamespace(phi_c=0.8))
    in_domain = ShearCellModel.in_domain

    def __init__(self, rate):
        self.rate = rate

    def rhs(self, t, y, out=None, index=None):
        out = np.empty_like(y) if out is None else out
        out[:] = self.rate
        return out

    def rhs_kernel(self, index):
        return (lambda y, index, Y, g, r, out: self.rhs(0.0, y, out)), index, None, None, None

    domain_margins = staticmethod(domain_margins)

    def mass_weights(self):
        return np.ones(3)

    def jacobian(self, t, y):
        return np.zeros((3, 3))


@pytest.mark.parametrize("name", [pytest.param("cvode", marks=needs_cvode), "scipy"])
@pytest.mark.parametrize("rate, t_exit", [(-1.0, 0.5), (1.0, 0.3)])
def test_leaving_0_phi_c_is_a_blow_up_with_the_last_good_state(name, rate, t_exit):
    model = _Drift(rate)
    stepper = STEPPERS[name](model, np.full(3, 0.5), 1.0, 1e-6, 1e-9)
    y, failure = stepper.advance(1.0)
    assert y is None and failure
    assert stepper.t_good <= t_exit + 1e-9
    phi = stepper.y_good
    assert phi == pytest.approx(np.full(3, 0.5 + rate * stepper.t_good), abs=1e-9)
    if name == "cvode":                           # root finding: t* is the exit time
        assert stepper.t_good == pytest.approx(t_exit, abs=1e-8)
        assert np.all(phi >= -1e-9) and np.all(phi <= 0.8 + 1e-9)
    else:                                         # the last step inside the domain
        assert stepper.t_good < t_exit and model.in_domain(phi)


@needs_cvode
def test_cvode_rejects_an_unknown_jacobian_option():
    case = load_case("inputs/fig7_icidr.toml", ["continuum.nz=21", "continuum.t_end=0.1"])
    with pytest.raises(ValueError, match="jacobian = 'dq'.*'exact'"):
        solve(case, integrator="cvode", jacobian="dq")
