"""Physics of the runs (sections 3.2, 5; figures 3, 4, 6, 7) with the paper's numbers, on
both integrators (``continuum.integrator``)."""

import numpy as np
import pytest
from scipy.signal import argrelmax

from continuum import solve
from continuum.convergence import sample
from continuum.integrators import INTEGRATORS, cvode_available
from icidr.case import load_case

MU_I = ["continuum.rheology=muI", "initial.kind=gaussian_w", "continuum.t_end=0.5"]
T_STAR_PAPER = 0.01052  # fig. 4a
BACKENDS = [pytest.param(name, marks=pytest.mark.skipif(
    name == "cvode" and not cvode_available(), reason="scikit-sundae not installed"))
    for name in INTEGRATORS]


@pytest.fixture(params=BACKENDS)
def integrator(request):
    return request.param


_RUNS = {}


def run(integrator, *overrides):
    """``solve`` of the default case with ``overrides``; each run is made once per session
    (the backend-agreement tests compare the runs the physics tests made)."""
    key = (integrator, *overrides)
    if key not in _RUNS:
        _RUNS[key] = solve(load_case(None, [f"continuum.integrator={integrator}", *overrides]))
    s = _RUNS[key]
    assert s.integrator == integrator
    return s


def both(*overrides):
    if not cvode_available():
        pytest.skip("scikit-sundae not installed")
    return run("cvode", *overrides), run("scipy", *overrides)


def test_mu_i_chebyshev_201_blows_up_at_the_papers_t_star(integrator):
    s = run(integrator, *MU_I, "continuum.scheme=chebyshev", "continuum.nz=201")
    assert s.status == "blew_up"
    assert abs(s.t_end - T_STAR_PAPER) < 0.1 * T_STAR_PAPER
    # blow-up is a result: the last good state is finite and at t*
    assert all(np.all(np.isfinite(v)) for v in s.last_state.values())
    assert s.t[-1] <= s.t_end and np.ptp(s.diagnostics["mass"]) < 1e-12


def test_mu_i_chebyshev_t_star_falls_as_nz_grows(integrator):
    t = [run(integrator, *MU_I, "continuum.scheme=chebyshev", f"continuum.nz={n}")
         for n in (81, 121, 201)]
    assert all(s.status == "blew_up" for s in t)
    assert t[0].t_end > t[1].t_end > t[2].t_end


def test_mu_i_fd_47_decays_to_steady_state(integrator):
    s = run(integrator, "continuum.rheology=muI", "initial.kind=gaussian_w",
            "continuum.scheme=fd", "continuum.nz=47", "continuum.t_end=10.0")
    assert s.status == "finished"
    wmax = s.diagnostics["w_max"]
    assert np.all(wmax[1:] < wmax[0])                # no growth (fig. 4a) ...
    assert wmax[-1] < 0.05 * wmax[0]                 # ... and decay towards (3.10)
    assert np.ptp(s.diagnostics["mass"]) < 1e-12


def test_mu_i_fd_201_blows_up(integrator):
    s = run(integrator, *MU_I, "continuum.scheme=fd", "continuum.nz=201")
    assert s.status == "blew_up" and s.t_end < 0.1


FIG7 = ["initial.kind=sine", "continuum.scheme=fd", "continuum.t_end=20.0",
        "continuum.n_outputs=201"]
FIG6 = ["initial.kind=gaussian_w", "continuum.scheme=fd", "continuum.t_end=20.0",
        "continuum.n_outputs=201"]


@pytest.fixture(scope="module", params=BACKENDS)
def fig7_fd(request):
    return {n: run(request.param, *FIG7, f"continuum.nz={n}") for n in (47, 201)}


@pytest.mark.parametrize("opts", [FIG6, FIG7], ids=["fig6", "fig7"])
def test_backends_agree_on_the_icidr_figures(opts):
    """Figs 6, 7 (FD Nz = 201, t in [0, 20]): CVODE and scipy's BDF differ by at most 1e-4
    in phi, u and w, max over output times and nodes (measured: 2e-8 for fig. 6, 2e-6 for
    fig. 7), and both conserve the mass to round-off."""
    a, b = both(*opts, "continuum.nz=201")
    assert a.status == b.status == "finished"
    assert np.array_equal(a.t, b.t) and len(a.t) == 201
    for f in ("phi", "u", "w"):
        assert np.max(np.abs(getattr(a, f) - getattr(b, f))) <= 1e-4, f
    for s in (a, b):
        assert np.ptp(s.diagnostics["mass"]) < 1e-12


def test_backends_agree_on_the_mu_i_chebyshev_t_star():
    """Fig. 3/4a: mu(I),Phi(I), Chebyshev Nz = 201 blows up at the same t* within 1 %
    (measured 0.0105798 vs 0.0105812)."""
    a, b = both(*MU_I, "continuum.scheme=chebyshev", "continuum.nz=201")
    assert a.status == b.status == "blew_up"
    assert abs(a.t_end - b.t_end) <= 0.01 * b.t_end


def _agree(coarse, fine, times):
    for t in times:
        i, j = np.argmin(abs(coarse.t - t)), np.argmin(abs(fine.t - t))
        assert coarse.t[i] == pytest.approx(t) and fine.t[j] == pytest.approx(t)
        for f, tol in (("u", 2e-3), ("w", 2e-3), ("phi", 5e-3)):
            err = np.max(np.abs(getattr(coarse, f)[i] - sample(fine, coarse.z, f)[j]))
            assert err < tol, (f, t, err)


def test_icidr_fd_47_and_201_agree(fig7_fd):
    """Fig. 7a-c: Nz = 47 and Nz = 201 lie on top of each other at t = 1, 3, 10."""
    assert all(s.status == "finished" for s in fig7_fd.values())
    _agree(fig7_fd[47], fig7_fd[201], (1.0, 3.0, 10.0))


def test_icidr_fd_w_max_has_a_local_maximum_near_t_3_and_decays(fig7_fd):
    """Fig. 7e: rapid readjustment, local max of |w|max near t = 3, then steady by t = 20."""
    for s in fig7_fd.values():
        t, wmax = s.t, s.diagnostics["w_max"]
        peaks = argrelmax(wmax)[0]
        assert len(peaks) == 1 and 2.0 < t[peaks[0]] < 4.0   # one local maximum, near t = 3
        assert np.all(wmax[t >= 15] < 0.02 * wmax[0])      # w has relaxed to 0 by t ~ 20
        # what remains at t = 20 is the slow phi mode (sec. 5: phi "decays much more
        # slowly"; u is slaved to it so that tau_xz stays uniform), of order 1e-2
        dphi = np.max(np.abs(s.phi - 0.78), axis=1)
        assert 0.005 < dphi[-1] < 0.05
        assert np.ptp(s.diagnostics["mass"]) < 1e-12
        assert np.all(s.diagnostics["dissipation"] > 0)


@pytest.mark.slow
def test_icidr_fd_agreement_centred_transport(integrator):
    """Fig. 7a-c, centred transport (upwind, the default: test_icidr_fd_47_and_201_agree)."""
    opts = ["initial.kind=sine", "continuum.scheme=fd", "continuum.transport=centred",
            "continuum.t_end=10.0", "continuum.output_times=[1.0, 3.0, 10.0]"]
    _agree(run(integrator, *opts, "continuum.nz=47"), run(integrator, *opts, "continuum.nz=201"),
           (1.0, 3.0, 10.0))


@pytest.mark.slow
def test_icidr_chebyshev_47_and_201_agree(integrator):
    opts = ["initial.kind=sine", "continuum.scheme=chebyshev", "continuum.t_end=10.0",
            "continuum.output_times=[1.0, 3.0, 10.0]"]
    _agree(run(integrator, *opts, "continuum.nz=47"), run(integrator, *opts, "continuum.nz=201"),
           (1.0, 3.0, 10.0))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["sine", "gaussian_w"])
def test_icidr_chebyshev_201_reaches_t_20(integrator, kind):
    """Chebyshev runs are as robust as FD: both ICs reach t = 20 (figs 6, 7)."""
    s = run(integrator, f"initial.kind={kind}", "continuum.scheme=chebyshev",
            "continuum.nz=201", "continuum.t_end=20.0")
    assert s.status == "finished" and s.t_end == 20.0
    assert s.diagnostics["w_max"][-1] < 5e-3 * s.diagnostics["w_max"][0]
    assert np.ptp(s.diagnostics["mass"]) < 1e-11


@pytest.mark.slow
def test_icidr_fig6_converges_to_steady_state(integrator):
    """Fig. 6: from IC 3.16 iCIDR decays to the linear steady state; Nz 47 and 201 agree."""
    opts = ["initial.kind=gaussian_w", "continuum.scheme=fd", "continuum.t_end=20.0"]
    a, b = run(integrator, *opts, "continuum.nz=47"), run(integrator, *opts, "continuum.nz=201")
    for s in (a, b):
        assert s.status == "finished"
        w = s.diagnostics["w_max"]
        assert w[np.searchsorted(s.t, 10.0)] < 0.05 * w[0]
    for f, tol in (("u", 2e-3), ("w", 2e-3), ("phi", 5e-3)):
        assert np.max(np.abs(getattr(a, f) - sample(b, a.z, f))) < tol


def test_mu_i_blows_up_from_ic_5_7_even_at_nz_47(integrator):
    """Sec. 5: for (5.7) mu(I),Phi(I) is strongly ill-posed; even the coarse FD grid fails."""
    s = run(integrator, "continuum.rheology=muI", "initial.kind=sine",
            "continuum.scheme=fd", "continuum.nz=47", "continuum.t_end=20.0")
    assert s.status == "blew_up" and s.t_end < 20.0
    assert all(np.all(np.isfinite(v)) for v in s.last_state.values())


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["gaussian_w", "sine"])
def test_fd_and_chebyshev_converge_to_the_same_icidr_solution(integrator, kind):
    """Cross-scheme check: FD Nz = 801 and Chebyshev Nz = 201 agree to < 1e-3 (measured:
    ~1e-4 in phi, <= 5e-5 in u, <= 5e-4 in w)."""
    opts = [f"initial.kind={kind}", "continuum.t_end=10.0",
            "continuum.output_times=[1.0, 3.0, 10.0]"]
    a = run(integrator, *opts, "continuum.scheme=fd", "continuum.nz=801")
    b = run(integrator, *opts, "continuum.scheme=chebyshev", "continuum.nz=201")
    for f in ("phi", "u", "w"):
        assert np.max(np.abs(sample(b, a.z, f) - getattr(a, f))) < 1e-3

