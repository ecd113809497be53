"""The semi-discrete system: exact steady state, mass conservation, exact Jacobian."""

import numpy as np
import pytest

from continuum.grids.chebyshev import ChebyshevGrid
from continuum.model import ShearCellModel
from icidr.case import load_case
from icidr.initial import InitialField

COMBOS = [(r, s, t) for r in ("muI", "icidr") for s, t in
          (("fd", "upwind"), ("fd", "centred"), ("chebyshev", "upwind"))]


def model(rheology, scheme, transport, nz, kind="steady", extra=()):
    c = load_case(None, [f"continuum.rheology={rheology}", f"continuum.scheme={scheme}",
                         f"continuum.transport={transport}", f"continuum.nz={nz}",
                         f"initial.kind={kind}", *extra])
    m = ShearCellModel.from_case(c)
    return m, m.initial_state(InitialField.from_case(c))


@pytest.mark.parametrize("rheology, scheme, transport", COMBOS)
@pytest.mark.parametrize("nz", [47, 201])
def test_steady_state_3_10_is_an_exact_discrete_equilibrium(rheology, scheme, transport, nz):
    m, y = model(rheology, scheme, transport, nz)
    f = m.rhs(0.0, y)
    # round-off bound: eps in u propagated through G, the flux functions and Div
    g = m.grid
    phi, u, w = m.unpack(y)
    T, S, dT, dS = m.rheo.flux_derivatives(*g.at_stress_points(phi, u, w))
    norm = (lambda M: abs(M).sum(axis=1).max())
    flux = max(np.abs(T).max(), np.abs(S).max())
    slope = max(np.abs(dT[1:]).max(), np.abs(dS[1:]).max())
    bound = np.finfo(float).eps * norm(g.Div) * (norm(g.G) * slope + flux) / phi.min()
    assert np.max(np.abs(f)) < 10 * bound
    assert np.max(np.abs(f)) < 1e-9


@pytest.mark.parametrize("rheology, scheme, transport", COMBOS)
@pytest.mark.parametrize("kind", ["sine", "gaussian_w"])
def test_discrete_mass_rate_vanishes(rheology, scheme, transport, kind):
    m, y = model(rheology, scheme, transport, 61, kind)
    dphi = m.rhs(0.0, y)[:m.n]
    assert abs(m.grid.weights @ dphi) < 1e-13


def test_clenshaw_curtis_weights_and_differentiation_are_exact():
    g = ChebyshevGrid(30.0, 21)
    z = g.z
    assert g.weights @ z ** 7 == pytest.approx(30.0 ** 8 / 8, rel=1e-13)
    assert np.allclose(g.D @ z ** 5, 5 * z ** 4, rtol=1e-10, atol=1e-8)
    e = np.zeros(21)
    e[0], e[-1] = -1, 1
    assert np.allclose(g.weights @ g.D, e, atol=1e-12)   # q^T D f = f(H) - f(0)


@pytest.mark.parametrize("rheology, scheme, transport", COMBOS)
@pytest.mark.parametrize("kind", ["sine", "gaussian_w"])
def test_jacobian_is_exact(rheology, scheme, transport, kind):
    """The assembled Jacobian equals a central-difference Jacobian of the right-hand side."""
    m, y = model(rheology, scheme, transport, 25, kind)
    rng = np.random.default_rng(1)
    y = y + 1e-3 * rng.standard_normal(y.size) * (np.arange(y.size) >= m.n)  # w, u off-grid
    J = m.jacobian(0.0, y)
    J = J.toarray() if hasattr(J, "toarray") else J
    Jn = np.empty_like(J)
    for k in range(y.size):
        e = np.zeros_like(y)
        e[k] = 1e-6 * max(1.0, abs(y[k]))
        Jn[:, k] = (m.rhs(0, y + e) - m.rhs(0, y - e)) / (2 * e[k])
    assert np.max(np.abs(J - Jn)) < 1e-6 * np.max(np.abs(J))


def test_fd_jacobian_is_block_tridiagonal():
    m, y = model("icidr", "fd", "upwind", 41, "sine")
    J = m.jacobian(0.0, y)
    assert J.shape == (m.size, m.size)
    assert J.nnz <= m.sparsity().nnz
    assert abs(J).multiply(m.sparsity()).nnz == (abs(J) > 0).nnz


@pytest.mark.parametrize("rheology, scheme, transport", COMBOS)
def test_fast_jacobian_equals_operator_algebra(rheology, scheme, transport):
    """The assembled fast paths (FD diagonals, node-major band; Chebyshev blocks) equal the
    generic operator-algebra Jacobian."""
    m, y = model(rheology, scheme, transport, 31, "sine")
    y = y + 1e-3 * np.random.default_rng(2).standard_normal(y.size) * (np.arange(y.size) >= m.n)
    J = m.jacobian(0.0, y)
    R = m.jacobian_operators(0.0, y)
    dense = (lambda M: M.toarray() if hasattr(M, "toarray") else M)
    J, R = dense(J), dense(R)
    assert np.max(np.abs(J - R)) < 1e-13 * np.max(np.abs(R))
    if not m.grid.dense:
        k, order = m.bandwidth, m.band_order
        node_major = np.zeros_like(J)
        m.jacobian_node_major(0.0, y, node_major)
        P = J[np.ix_(order, order)]
        r, c = np.nonzero(np.abs(P) > 0)
        assert np.max(np.abs(r - c)) <= k
        assert np.array_equal(node_major, P)


@pytest.mark.parametrize("rheology", ["muI", "icidr"])
def test_saturating_phi_form_keeps_the_exact_steady_state(rheology):
    """The alternative Phi(I) below (2.11) plugs in: (3.10) is still an exact equilibrium."""
    m, y = model(rheology, "fd", "upwind", 47, "steady",
                 ["material.phi_form=saturating", "material.phi_min=0.6", "material.I_star=0.3"])
    assert np.max(np.abs(m.rhs(0.0, y))) < 1e-13

