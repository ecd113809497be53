"""The continuum twin of the forced DEM cell (continuum/forced_cell.py): the periodic
Lees-Edwards cell with the body force of [forcing] (continuum.scheme = "periodic")."""

import numpy as np
import pytest

from continuum import solve
from continuum.forced_cell import steady_state
from continuum.io import read_profiles, write_profiles
from continuum.rheology import rheology_from_case
from continuum.solver import model_from_case
from icidr.case import CaseError, load_case, packaged_case
from icidr.initial import InitialField

KOLMO = load_case(packaged_case("kolmogorov"), ["continuum.scheme=periodic",
                                                "continuum.nz=60", "initial.kind=steady"])


def _case(**over):
    return KOLMO.replace({k.replace("__", "."): v for k, v in over.items()})


def _model(**over):
    c = _case(**over)
    m = model_from_case(c)
    return c, m, m.initial_state(InitialField.from_case(c))


@pytest.mark.parametrize("rheology", ["icidr", "fluidity", "temperature"])
def test_uniform_shear_is_an_exact_steady_state_without_force(rheology):
    """F = 0: u = z/H, phi = phi0, w = 0 (and g = g_loc) is a discrete steady state of the
    periodic cell to round-off; with F > 0 it is not (the force acts)."""
    _, m, y0 = _model(forcing__amplitude=0.0, continuum__rheology=rheology)
    assert np.abs(m.rhs(0.0, y0)).max() < 1e-14
    _, m, y0 = _model(continuum__rheology=rheology)
    assert np.abs(m.rhs(0.0, y0)[m.n:2 * m.n]).max() > 1e-3


@pytest.mark.parametrize("nz, rheology", [(60, "fluidity"), (61, "fluidity"),
                                          (61, "temperature")])
def test_complex_step_jacobian_matches_finite_differences(nz, rheology):
    """The ring colouring (N a multiple of 5 or not) gives the whole Jacobian, wrap-around
    entries included (the temperature model with conduction: its widest stencil)."""
    _, m, y0 = _model(continuum__rheology=rheology, continuum__nz=nz, material__temperature_K=1.0)
    y = y0 + 1e-3 * np.sin(np.arange(y0.size))
    J = m.jacobian(0.0, y).toarray()
    eps = 1e-6
    E = np.eye(y.size) * eps
    Jfd = np.array([(m.rhs(0.0, y + e) - m.rhs(0.0, y - e)) / (2 * eps) for e in E]).T
    assert np.abs(J - Jfd).max() < 1e-6 * np.abs(Jfd).max()
    assert abs(J[m.n, 2 * m.n - 1]) > 0          # u' at node 0 reads u' at node N-1


def test_linear_kolmogorov_response_of_icidr():
    """F -> 0: the steady forced state is the linear response of the uniform shear. With w =
    0 the force balance T_z = -phi0 F sin(2 pi z/H) and a uniform S give
    u'_z = phi0 F H/(2 pi) cos(2 pi z/H)/eta, eta = T_uz - T_phi S_uz/S_phi (the rheology's
    exact derivatives at phi0, u_z = 1/H), so the amplitude of u' is phi0 F (H/2 pi)^2/eta;
    measured within 0.5 % at Nz = 60, the residual O(F^2) and O(h^2); phi follows from S
    uniform, delta phi = -(S_uz/S_phi) delta u_z."""
    F = 1e-5
    c, m, y0 = _model(forcing__amplitude=F)
    ys = steady_state(m, y0)
    phi, u, w = m.unpack(ys)
    amp = np.ptp(u - m.grid.z / c.cell.H) / 2
    _, _, dT, dS = rheology_from_case(c).flux_derivatives(c.cell.phi0, 1 / c.cell.H, 0.0)
    eta = dT[1] - dT[0] * dS[1] / dS[0]
    expect = c.cell.phi0 * F * (c.cell.H / (2 * np.pi)) ** 2 / eta
    assert amp == pytest.approx(expect, rel=5e-3)
    phis, uz, _ = m.grid.at_stress_points(phi, u - m.grid.z / c.cell.H, w)
    dphi = -dS[1] / dS[0] * (uz - 1 / c.cell.H)             # S uniform: the phi response
    assert np.abs(phis - c.cell.phi0 - dphi).max() < 0.01 * np.abs(dphi).max()
    assert np.abs(w).max() < 1e-15 and np.abs(m.rhs(0.0, ys)).max() < 1e-12
    assert phi.sum() == pytest.approx(c.cell.phi0 * m.n, rel=1e-13)


def test_fluidity_with_no_cooperativity_is_icidr_in_the_steady_forced_cell():
    """A = 0: a steady g is g_loc, so the steady forced state is iCIDR's; A = 0.5 spreads
    the fluidity and changes it by more than 1 %."""
    F = 1e-5
    _, mi, yi = _model(forcing__amplitude=F)
    ui = mi.unpack(steady_state(mi, yi))[1]
    out = {}
    for A in (0.0, 0.5):
        _, m, y0 = _model(forcing__amplitude=F, continuum__rheology="fluidity",
                          material__fluidity_A=A)
        out[A] = m.unpack(steady_state(m, y0))[1]
    scale = np.ptp(ui - mi.grid.z / 30)                     # the deviation's size
    assert np.abs(out[0.0] - ui).max() < 1e-8 * scale
    amp = {A: np.ptp(u - mi.grid.z / 30) for A, u in out.items()}
    assert abs(amp[0.5] / amp[0.0] - 1) > 0.01


def test_transient_forced_cell_conserves_mass_and_writes_its_fields(tmp_path):
    """A transient run of the packaged forced cell (fluidity, F = 0.004): mass to
    round-off, g > 0, the force builds a velocity deviation of its own shape (T_z = -phi f:
    u'_z ~ cos, u' ~ sin(2 pi z/H)), and profiles.nc carries g at the N faces."""
    c = _case(continuum__rheology="fluidity", continuum__t_end=20.0,
              continuum__output_times=[0.0, 10.0, 20.0])
    sol = solve(c)
    assert sol.status == "finished"
    m0 = sol.diagnostics["mass"]
    assert np.abs(m0 - m0[0]).max() < 1e-12 * m0[0]
    assert np.all(sol.extra["g"] > 0) and sol.extra["g"].shape == (3, 60)
    dev = sol.u[-1] - sol.z / c.cell.H
    shape = np.cos(2 * np.pi * sol.z / c.cell.H)
    assert abs(np.corrcoef(dev - dev.mean(), np.sin(2 * np.pi * sol.z / c.cell.H))[0, 1]) > 0.9
    assert abs(np.corrcoef(dev, shape)[0, 1]) < 0.2
    write_profiles(sol, tmp_path / "p.nc")
    back = read_profiles(tmp_path / "p.nc")
    np.testing.assert_array_equal(back.extra["g"], sol.extra["g"])


def test_a_model_not_written_for_the_periodic_grid_is_refused(monkeypatch):
    """A registered model whose equations are written for the shear cell only
    (``periodic = False``) is refused on the periodic grid by name."""
    from continuum.face_field import MODELS

    monkeypatch.setattr(MODELS["temperature"], "periodic", False)
    with pytest.raises(CaseError, match=r"continuum.rheology = 'temperature'.*'fluidity'"):
        model_from_case(_case(continuum__rheology="temperature"))


def test_a_twin_against_its_own_profiles(tmp_path):
    """compare.stats.forced_twin: a twin compared with its own bin profiles has chi^2 = 0;
    moved by one SE in every bin of one field, chi^2 of that field = the bin count; the
    profiles are the window means (phi's mean is phi0, mass conserved)."""
    from types import SimpleNamespace

    from compare.stats.forced_twin import FIELDS, compare_twin, twin_case

    c = twin_case(_case(dem__steady_time=20.0, dem__steady_window=10.0), {}, nz=60)
    z = np.arange(1.0, 30.0, 2.0)
    first = compare_twin("icidr", c, SimpleNamespace(
        z=z, bin_height=2.0, mean={f: np.zeros(15) for f in FIELDS},
        se={f: np.ones(15) for f in FIELDS}))
    prof = first.profiles
    assert prof["phi"].mean() == pytest.approx(c.cell.phi0, rel=1e-12)
    se = {f: 0.01 * np.abs(prof[f]).max() * np.ones(15) for f in FIELDS}
    same = compare_twin("icidr", c, SimpleNamespace(z=z, bin_height=2.0, mean=prof, se=se))
    assert max(same.chi2.values()) < 1e-18 and same.dof == 15
    moved = dict(prof, tau=prof["tau"] + se["tau"])
    off = compare_twin("icidr", c, SimpleNamespace(z=z, bin_height=2.0, mean=moved, se=se))
    assert off.chi2["tau"] == pytest.approx(15.0, rel=1e-9) and off.chi2["phi"] < 1e-18
