"""The semi-discrete shear cell: dy/dt = f(y) and its exact Jacobian (method of lines).

Equations (3.13)-(3.15) / (5.3)-(5.6) written with the rheology's local flux functions
T = tau_xz(phi, u_z, w_z) and S = sigma_zz(phi, u_z, w_z) (:mod:`continuum.rheology`):

    phi_t = -(phi w)_z,    u_t = T_z/phi - w u_z,    w_t = S_z/phi - w w_z,

walls u(0) = 0, u(H) = 1, w(0) = w(H) = 0 (3.9), phi free. The grid (``FDGrid`` or
``ChebyshevGrid``) supplies the linear operators: A (nodes -> stress points, mean), G
(gradient at stress points), Div (stress points -> nodes), the phi flux and the nodal
advection. The state is ``y = [phi (N), u (N-2 interior), w (N-2 interior)]``.

The Jacobian is assembled by the chain rule from those operators and the exact
(complex-step) derivatives of T and S, e.g. d(T_z/phi)/du = diag(1/phi) Div diag(dT/du_z) G:
block-tridiagonal (``scipy.sparse``) for FD, dense and exact for Chebyshev. The upwind
choice is frozen at the current state (the exact derivative away from w = 0).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from continuum.chebyshev import ChebyshevGrid
from continuum.fd import FDGrid
from continuum.rheology import Rheology, chi, rheology_from_case, stress_power

GRIDS = {"fd": FDGrid, "chebyshev": ChebyshevGrid}


def grid_from_case(case):
    c = case.continuum
    return GRIDS[c.scheme](case.cell.H, c.nz, c.transport)


class ShearCellModel:
    """Right-hand side, Jacobian and diagnostics of one discretised case."""

    def __init__(self, grid, rheology: Rheology, u_top: float = 1.0):
        self.grid, self.rheo, self.u_top = grid, rheology, float(u_top)
        n = grid.n
        self.n = n
        self.size = 3 * n - 4
        # indices of the unknowns in the full (phi, u, w) vector of length 3n
        self.unknown = np.concatenate([np.arange(n), n + np.arange(1, n - 1),
                                       2 * n + np.arange(1, n - 1)])

    @classmethod
    def from_case(cls, case):
        return cls(grid_from_case(case), rheology_from_case(case))

    # -- state packing ----------------------------------------------------------------------
    def pack(self, phi, u, w):
        return np.concatenate([phi, u[1:-1], w[1:-1]])

    def unpack(self, y):
        """(phi, u, w) on all nodes, the walls set by (3.9)."""
        n = self.n
        phi = y[:n]
        u = np.empty(n, dtype=y.dtype)
        w = np.zeros(n, dtype=y.dtype)
        u[0], u[-1] = 0.0, self.u_top
        u[1:-1] = y[n:2 * n - 2]
        w[1:-1] = y[2 * n - 2:]
        return phi, u, w

    def initial_state(self, field):
        z = self.grid.z
        return self.pack(field.phi(z), field.u(z), field.w(z))

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y):
        g = self.grid
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S = self.rheo.stresses(phis, uz, wz)
        dphi = -g.div(g.mass_flux(phi, w))
        du = g.div(T) / phi - g.advect(w, u)
        dw = g.div(S) / phi - g.advect(w, w)
        return np.concatenate([dphi, du[1:-1], dw[1:-1]])

    # -- Jacobian ---------------------------------------------------------------------------
    def jacobian(self, t, y):
        g = self.grid
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S, dT, dS = self.rheo.flux_derivatives(phis, uz, wz)
        dense = g.dense
        if dense:
            def rows(v, M):
                return v[:, None] * M

            def diag(v):
                return np.diag(v)
        else:
            def rows(v, M):
                return sp.diags(v) @ M

            def diag(v):
                return sp.diags(v)
        A, G, Div = g.A, g.G, g.Div
        inv_phi = 1 / phi
        Fphi, Fw = g.mass_flux_jac(phi, w)
        Jpp = -(Div @ Fphi)
        Jpw = -(Div @ Fw)
        Jpu = 0 * Jpp

        def momentum(dX, X):
            """d(X_z/phi) w.r.t. (phi, u, w) for X = T or S."""
            divX = g.div(X)
            jphi = rows(inv_phi, Div @ rows(dX[0], A)) - diag(divX * inv_phi ** 2)
            ju = rows(inv_phi, Div @ rows(dX[1], G))
            jw = rows(inv_phi, Div @ rows(dX[2], G))
            return jphi, ju, jw

        Juphi, Juu, Juw = momentum(dT, T)
        Jwphi, Jwu, Jww = momentum(dS, S)
        adv_w_u, adv_f_u = g.advect_jac(w, u)
        adv_w_w, adv_f_w = g.advect_jac(w, w)
        Juu = Juu - adv_f_u
        Juw = Juw - adv_w_u
        Jww = Jww - adv_f_w - adv_w_w
        blocks = [[Jpp, Jpu, Jpw], [Juphi, Juu, Juw], [Jwphi, Jwu, Jww]]
        k = self.unknown
        if dense:
            return np.block(blocks)[np.ix_(k, k)]
        J = sp.bmat(blocks, format="csr")
        return J[k][:, k].tocsc()

    def sparsity(self):
        """Structural non-zeros of the Jacobian (for a finite-difference Jacobian baseline)."""
        n = self.n
        if self.grid.dense:
            return None
        band = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n))
        return sp.bmat([[band] * 3] * 3, format="csr")[self.unknown][:, self.unknown]

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostics(self, y):
        """|w|max, mass (3.11), dissipation (B 3) integrated over z, max chi (A 18)."""
        g = self.grid
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S = self.rheo.stresses(phis, uz, wz)
        return {
            "w_max": float(np.max(np.abs(w))),
            "mass": float(g.weights @ phi),
            "dissipation": float(g.stress_weights @ stress_power(T, S, uz, wz)),
            "chi_max": float(np.max(chi(self.rheo.mat, phis, uz, wz))),
        }
