"""Constitutive laws of sections 2-5 and appendices A, B: identities that pin each formula."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from continuum.rheology import (ICIDR, Material, MuIPhiI, bagnold_pressure, chi, dilatancy,
                                icidr_dissipation, icidr_pressure, inertial_number,
                                strain_norm, stress_power, yield_function)
from icidr.case import load_case
from icidr.initial import InitialField

MAT = Material()
phis = st.floats(0.55, 0.815)
grads = st.floats(-5, 5)


def test_table_1_friction_and_psi():
    assert MAT.mu(0.0) == pytest.approx(0.248) and MAT.mu(1e12) == pytest.approx(0.588)
    assert MAT.mu(0.145) == pytest.approx((0.248 + 0.588) / 2)     # I = I0: half way, (2.10)
    assert MAT.Psi(0.78) == pytest.approx((0.817 - 0.78) / 0.314)  # (2.13)


@pytest.mark.parametrize("form", ["linear", "saturating"])
def test_psi_inverts_phi(form):
    m = Material(phi_form=form, phi_min=0.6, I_star=0.5)
    I = np.linspace(0.01, 2, 50)
    assert np.allclose(m.Psi(m.Phi(I)), I, rtol=1e-12)


@given(phis, grads)
def test_icidr_pressure_is_bagnold_without_dilation(phi, u_z):
    """With w_z = 0, (5.1)/(4.12) must equal (2.14)/(3.6): pins the (5.6) erratum."""
    assert icidr_pressure(MAT, phi, u_z, 0.0) == pytest.approx(
        bagnold_pressure(MAT, phi, u_z, 0.0), rel=1e-12, abs=1e-300)
    # and (2.14) written with ||S|| (ERRATA 1: ||S|| = sqrt(u_z^2 + w_z^2)/2)
    assert bagnold_pressure(MAT, phi, u_z, 0.0) == pytest.approx(
        (2 * strain_norm(u_z, 0.0) / MAT.Psi(phi)) ** 2, rel=1e-12, abs=1e-300)


@given(phis, grads, grads)
def test_icidr_pressure_solves_the_flow_rule(phi, u_z, w_z):
    """p of (4.12) with I = 2||S||/sqrt(p) (2.9) satisfies (4.2) div u = 2 f ||S|| with f (4.8),
    and I equals the root (4.10)."""
    S = strain_norm(u_z, w_z)
    if S < 1e-3:
        return
    p = icidr_pressure(MAT, phi, u_z, w_z)
    I = 2 * S / np.sqrt(p)
    assert 2 * dilatancy(MAT, I, phi) * S == pytest.approx(w_z, rel=1e-8, abs=1e-10)
    assert inertial_number(MAT, phi, w_z, S) == pytest.approx(I, rel=1e-8)


@given(phis, grads, grads)
def test_icidr_stresses_follow_the_yield_function(phi, u_z, w_z):
    """||tau|| = Y(p, I, phi) (4.1), (4.7), with tau of (5.2)."""
    S = strain_norm(u_z, w_z)
    if S < 1e-3:
        return
    T, Szz = ICIDR(MAT).stresses(phi, u_z, w_z)
    p = icidr_pressure(MAT, phi, u_z, w_z)
    tau_zz = Szz + p
    norm_tau = np.sqrt(T * T + tau_zz * tau_zz)      # ||tau|| = sqrt(tr(tau^2)/2)
    I = 2 * S / np.sqrt(p)
    assert norm_tau == pytest.approx(yield_function(MAT, p, I, phi), rel=1e-9)


@settings(max_examples=300)
@given(phis, grads, grads)
def test_icidr_dissipation_nonnegative_and_equals_stress_power(phi, u_z, w_z):
    """(B 6) >= 0 and equals tr(sigma D) = tau_xz u_z + sigma_zz w_z (B 3) of the solver's
    own stresses."""
    T, S = ICIDR(MAT).stresses(phi, u_z, w_z)
    D = icidr_dissipation(MAT, phi, u_z, w_z)
    assert D >= 0
    assert stress_power(T, S, u_z, w_z) == pytest.approx(D, rel=1e-9, abs=1e-12)


def test_mu_i_is_not_dissipative_everywhere():
    """App. B: mu(I),Phi(I) stress power can be negative (strong dilation, weak shear)."""
    T, S = MuIPhiI(MAT).stresses(0.78, 0.001, 0.05)
    assert stress_power(T, S, 0.001, 0.05) < 0


@pytest.mark.parametrize("cls", [MuIPhiI, ICIDR])
def test_flux_derivatives_match_finite_differences(cls):
    r = cls(MAT)
    x = np.array([0.78, 0.05, 0.03])
    _, _, dT, dS = r.flux_derivatives(*x)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-7
        Tp, Sp = r.stresses(*(x + e))
        Tm, Sm = r.stresses(*(x - e))
        assert dT[k] == pytest.approx((Tp - Tm) / 2e-7, rel=1e-6)
        assert dS[k] == pytest.approx((Sp - Sm) / 2e-7, rel=1e-6)


def test_chi_of_ic_5_7_central_region_and_two_singular_points():
    """Fig. 7d: chi > 0 on a central region that contains two points where u_z = 0."""
    c = load_case(None, ["initial.kind=sine"])
    f = InitialField.from_case(c)
    z = np.linspace(0, 30, 30001)
    u_z = np.gradient(f.u(z), z)
    w_z = np.gradient(f.w(z), z)
    x = chi(MAT, f.phi(z), u_z, w_z)
    pos = x > 0
    edges = np.flatnonzero(np.diff(pos.astype(int)))
    assert len(edges) == 2                      # one region where chi > 0 ...
    lo, hi = z[edges[0]], z[edges[1]]
    assert lo < 15 < hi and 5 < lo and hi < 25  # ... in the centre
    roots = z[np.flatnonzero(np.diff(np.sign(u_z)))]
    assert len(roots) == 2 and np.all((roots > lo) & (roots < hi))


def test_chi_of_ic_3_16_positive_in_centre_only():
    """Fig. 2d: chi > 0 in the centre of the domain (where w_z is largest)."""
    c = load_case(None, ["initial.kind=gaussian_w"])
    f = InitialField.from_case(c)
    z = np.linspace(0, 30, 3001)
    x = chi(MAT, f.phi(z), np.gradient(f.u(z), z), np.gradient(f.w(z), z))
    assert x[1500] > 0 and x[0] < 0 and x[-1] < 0
    assert np.all(z[x > 0] > 14) and np.all(z[x > 0] < 16)
