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


# -- the symbol from the model's own right-hand side (patch_symbol): any model, extra field too --

def _fig8_states():
    """(phi, u_z, w_z) at the stress points of the (5.7) field of Figure 8 (Nz = 201)."""
    from continuum.grid import grid_from_case
    from icidr.case import packaged_case
    from icidr.initial import InitialField

    c = load_case(packaged_case("fig8_validate"))
    g, f = grid_from_case(c), InitialField.from_case(c)
    return g.at_stress_points(f.phi(g.z), f.u(g.z), f.w(g.z))


def _model(name, **mat):
    import dataclasses

    from continuum.stability import PatchModel

    return PatchModel(name, dataclasses.replace(MAT, **mat))


@pytest.mark.parametrize("name", ["icidr", "muI"])
def test_patch_symbol_of_a_local_rheology_is_a4_to_second_order_in_eta(name):
    """The generic route (the model's rates on patches of spacing eta/xi) reproduces (A 4)
    from the flux derivatives, w and w_z != 0 included: entries to 2e-7 of the largest at
    eta = 1e-3, the error falling like eta^2 (a discretisation, not a coincidence), and the
    growth rates (muI's up to 1e10) to 1e-6 relative."""
    from continuum.rheology import RHEOLOGIES
    from continuum.stability import patch_symbol, symbol

    rng = np.random.default_rng(3)
    phi, uz = rng.uniform(0.7, 0.81, 40), rng.uniform(-1, 1, 40)
    wz, w = rng.uniform(-0.2, 0.2, 40), rng.uniform(-0.1, 0.1, 40)
    xi = np.logspace(0, 5, 6)
    ref = symbol(RHEOLOGIES[name](MAT), phi, uz, wz, xi, w)
    scale = np.abs(ref).max(axis=(-1, -2), keepdims=True)
    err = [np.abs(patch_symbol(_model(name), phi, uz, wz, xi, w, eta=eta) - ref) / scale
           for eta in (2e-3, 1e-3)]
    assert err[1].max() < 2e-7
    assert 3.5 < err[0].max() / err[1].max() < 4.5                # O(eta^2)
    g_ref = np.linalg.eigvals(ref).real.max(-1)
    g = np.linalg.eigvals(patch_symbol(_model(name), phi, uz, wz, xi, w)).real.max(-1)
    assert np.allclose(g, g_ref, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name, over", [
    ("fluidity", {"material.fluidity_A": 0.5, "material.fluidity_T0": 0.01}),
    ("temperature", {"material.temperature_K": 1.0}),
])
def test_discrete_jacobian_about_uniform_shear_converges_to_the_4_field_symbol(name, over):
    """The solver's own Jacobian (FD, walls) at the uniform steady shear (3.10) has the
    eigenvalues of the 4-field symbol (all terms: ``lower_order=True``) at xi_k = k pi/H
    (phi, g, Tg ~ cos, u, w ~ sin: exact modes of the walled cell), to second order in h:
    relative errors for k = 1..5 fall by ~4 from Nz = 101 to 201 and are < 2e-3 there."""
    from continuum.solver import model_from_case
    from continuum.stability import PatchModel, patch_symbol
    from icidr.case import packaged_case
    from icidr.initial import InitialField

    errs = []
    for nz in (101, 201):
        c = load_case(packaged_case("fig8_validate")).replace(
            {"continuum.nz": nz, "continuum.rheology": name, "initial.kind": "steady", **over})
        m = model_from_case(c)
        ev = np.linalg.eigvals(m.jacobian(0.0, m.initial_state(InitialField.from_case(c)))
                               .toarray())
        xi = np.arange(1, 6) * np.pi / c.cell.H
        lam = np.linalg.eigvals(patch_symbol(PatchModel(name, Material.from_case(c)), 0.78,
                                             1 / c.cell.H, 0.0, xi, lower_order=True))[0]
        assert lam.shape == (5, 4)
        errs.append(np.array([np.abs(ev - x).min() / abs(x) for x in lam.ravel()]))
    assert errs[1].max() < 2e-3
    assert np.all(errs[0] / errs[1] > 3.5)


def test_mu_i_through_the_patch_route_stays_ill_posed():
    """mu(I),Phi(I) through the generic route at the (5.7) state: where chi > 0, Re lambda
    ~ Lambda xi^2 (a decade in xi multiplies it by 100 within 0.1 %), bounded where chi < 0."""
    from continuum.stability import patch_growth_rate

    phi, uz, wz = _fig8_states()
    ill = chi(MAT, phi, uz, wz) > 0
    assert 0 < ill.sum() < ill.size
    g = patch_growth_rate(_model("muI"), phi, uz, wz, np.array([1e4, 1e5]))
    assert np.allclose(g[ill, 1] / g[ill, 0], 100, rtol=1e-3)
    assert g[ill, 0].min() > 1e5
    assert np.abs(g[~ill]).max() < 10


@pytest.mark.parametrize("name, mat", [
    ("fluidity", {}), ("fluidity", {"fluidity_T0": 0.1}), ("fluidity", {"fluidity_A": 0.0}),
    ("temperature", {}), ("temperature", {"temperature_K": 1.0}),
    ("temperature", {"temperature_inertia": 0.3}),
])
def test_non_local_models_growth_bounded_as_xi_to_infinity(name, mat):
    """Fluidity (T0 > 0) and temperature (K >= 0, inertia > 0), default parameters and
    variants, at the (5.7) state: max Re lambda at xi = 1e3, 1e4, 1e5 finite, below 1 and
    within 1 % of each other; Lambda = Re lambda/xi^2 ~ 0 (mu(I)'s is 2.3 here)."""
    from continuum.stability import patch_growth_rate

    g = patch_growth_rate(_model(name, **mat), *_fig8_states(), np.array([1e3, 1e4, 1e5]))
    top = g.max(axis=0)
    assert np.all(np.isfinite(top)) and top.max() < 1.0
    assert np.allclose(top, top[-1], rtol=1e-2)
    assert top[-1] / 1e10 < 1e-9


def test_fluidity_bound_set_by_the_frozen_fluidity_block_not_by_t0():
    """With A > 0 the g row's A^2 xi^2 term freezes g at large xi, and T0 scales that whole
    row: the xi -> inf bound is the (phi, u, w) block's with g held fixed, whatever A and T0
    (measured 0.21060 at the (5.7) state for (A, T0) = (0.5, 0.01), (0.5, 0.005), (1, 0.1);
    NOT ~ 1/T0: halving T0 changes it by < 1e-4 relative). The 1/T0 of the discrete spectra at (3.16)
    (docs/nonlocal.md) is a lower-order effect of that non-uniform state."""
    from continuum.stability import patch_symbol

    states = _fig8_states()
    tops = []
    for A, T0 in ((0.5, 0.01), (0.5, 0.005), (1.0, 0.1)):
        S = patch_symbol(_model("fluidity", fluidity_A=A, fluidity_T0=T0), *states,
                         np.array([1e4]))
        g4 = np.linalg.eigvals(S).real.max(-1)
        g3 = np.linalg.eigvals(S[..., :3, :3]).real.max(-1)       # g frozen
        assert np.abs(g4 - g3).max() < 1e-6
        tops.append(g4.max())
    assert np.allclose(tops, tops[0], rtol=1e-4)
    assert 0.15 < tops[0] < 0.3


@pytest.mark.parametrize("name, mat", [
    ("fluidity", {"fluidity_A": 0.0, "fluidity_T0": 0.01}),
    ("fluidity", {"fluidity_A": 0.0, "fluidity_T0": 0.1}),
    ("temperature", {"temperature_K": 0.0}),
    ("temperature", {"temperature_K": 0.0, "temperature_inertia": 0.3}),
])
def test_zero_strength_reduced_block_is_icidr_and_fast_limit_gives_its_eigenvalues(name, mat):
    """With no non-local strength (A = 0; K = 0) and w = 0, F's row has no spatial operator:
    F_t = G(phi, u_z, w_z, F), G = 0 at F = F_loc, and the stresses at F_loc are iCIDR's.
    So the (phi, u, w) block reduced by F's row (Schur complement A11 - A12 A22^-1 A21)
    is iCIDR's (A 4) exactly, at every xi and whatever T0 or inertia (to the patch's
    O(eta^2)), while the raw block (F frozen) is not (differs by > 50 %). The eigenvalues
    are iCIDR's only in the fast limit: T0 or inertia -> 0 brings the growth rate to
    iCIDR's linearly (T0 = 1e-4: within 2e-4)."""
    from continuum.rheology import RHEOLOGIES
    from continuum.stability import patch_growth_rate, patch_symbol, symbol

    states = _fig8_states()
    xi = np.logspace(0, 4, 5)
    S = patch_symbol(_model(name, **mat), *states, xi)
    ref = symbol(RHEOLOGIES["icidr"](MAT), *states, xi)
    scale = np.abs(ref).max(axis=(-1, -2), keepdims=True)
    reduced = S[..., :3, :3] - S[..., :3, 3:] @ S[..., 3:, :3] / S[..., 3:, 3:]
    assert (np.abs(reduced - ref) / scale).max() < 1e-5
    assert (np.abs(S[..., :3, :3] - ref) / scale).max() > 0.5
    fast = {"fluidity_T0": 1e-4} if name == "fluidity" else {"temperature_inertia": 1e-4}
    model = _model(name, **{**mat, **fast})
    g, g_ref = patch_growth_rate(model, *states, xi), np.linalg.eigvals(ref).real.max(-1)
    assert np.abs(g - g_ref).max() < 2e-4


def test_cli_stability_of_a_non_local_case(tmp_path, capsys):
    """``icidr stability`` with continuum.rheology = fluidity: the muI/icidr columns of
    the icidr run, plus Lambda_fluidity and max_growth_fluidity; the printed bound."""
    from icidr.cli import main

    assert main(["stability", "fig8_validate", "--out", str(tmp_path / "i")]) == 0
    assert main(["stability", "fig8_validate", "--set", "continuum.rheology=fluidity",
                 "--out", str(tmp_path / "f")]) == 0
    out = capsys.readouterr().out
    assert "fluidity (4 fields: phi, u, w, g)" in out
    ref = np.genfromtxt(tmp_path / "i" / "stability.csv", delimiter=",", names=True)
    new = np.genfromtxt(tmp_path / "f" / "stability.csv", delimiter=",", names=True)
    assert new.dtype.names == ref.dtype.names + ("Lambda_fluidity", "max_growth_fluidity")
    for k in ref.dtype.names:
        assert np.array_equal(new[k], ref[k])
    assert 0 < new["max_growth_fluidity"].max() < 1
    assert np.abs(new["Lambda_fluidity"]).max() < 1e-8
